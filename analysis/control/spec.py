"""The loop a damping controller runs in and the targets of its design: every default, once.

:class:`LoopSpec` is what the linear models (:func:`analysis.control.closed_loop.measured_plant`,
:func:`~analysis.control.closed_loop.closed_loop_linear`), the sampled-loop model, the
co-simulation (:class:`analysis.control.cosim.LoopConfig`) and a controller file's ``factsdse``
block agree on; :class:`DesignSpec` holds the targets and fixed blocks of the robust TISO design
(:func:`analysis.control.design.design_tiso`, the ``factsdse design`` options).  A function that
takes one of these quantities as a keyword argument defaults it from :data:`LOOP`,
:data:`DESIGN` or :data:`RESIDUE_DESIGN`; no other module writes the numbers.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

__all__ = ["LoopSpec", "DesignSpec", "LOOP", "DESIGN", "RESIDUE_DESIGN", "CONVENTIONAL_TW", "ZETA_LOST_MAX"]


@dataclass(frozen=True)
class LoopSpec:
    """The implemented loop of a supplementary damping controller on the SVC.

    ``delay_s``: 0.1 s
        Transport delay of the remote (wide-area) signal (thesis sec. 2.6).
    ``pade_order``: 2
        Order of the Pade approximant of that delay in the linear models (thesis sec. 2.6); also
        what a controller file without the field was designed with.  The TISO design uses 4
        (:data:`DESIGN`).
    ``ts``: 0.01 s
        PMU reporting period = controller sample period (100 frames/s).
    ``compute_frames``: 1
        Frames between a measurement and the V_sup computed from it (frame k's result is
        applied at frame k+1); with the zero-order hold an input delay of
        :math:`T_s(c + 1/2)` (:func:`analysis.control.closed_loop.hold_and_compute_delay`).
    ``vsup_limits``: (-0.1, 0.1) pu
        Limits of the controller output V_sup.
    """

    delay_s: float = 0.1
    pade_order: int = 2
    ts: float = 0.01
    compute_frames: int = 1
    vsup_limits: tuple[float, float] = (-0.1, 0.1)

    @classmethod
    def from_meta(cls, meta: dict) -> LoopSpec:
        """The loop a controller file's ``factsdse`` block records (``delay_s``, ``pade_order``,
        ``sample_s``, ``compute_delay_frames``, ``vsup_limits``); what it lacks is the default."""
        d = LOOP
        return cls(delay_s=meta.get("delay_s", d.delay_s), pade_order=meta.get("pade_order", d.pade_order),
                   ts=meta.get("sample_s", d.ts), compute_frames=meta.get("compute_delay_frames", d.compute_frames),
                   vsup_limits=tuple(meta.get("vsup_limits", d.vsup_limits)))


#: The defaults of :class:`LoopSpec`.
LOOP = LoopSpec()

#: Washout time constant (s) of the conventional lead-lag SDC and of the residue-angle TISO.
CONVENTIONAL_TW = 10.0

#: Cap on the damping sought with the remote signal lost when none is given: ``min(zeta, 0.08)``
#: (only the local signal acts then, so a lower target is reachable).
ZETA_LOST_MAX = 0.08


@dataclass(frozen=True)
class DesignSpec:
    """Targets and fixed blocks of a TISO design (the ``factsdse design`` options' defaults).

    ``zeta``: 0.12
        Damping ratio sought for every design-plant mode with both signals.
    ``zeta_lost``: None
        The same with the remote signal lost; None: :meth:`zeta_lost_target` =
        ``min(zeta, ZETA_LOST_MAX)``.
    ``alpha``: 0.2 1/s
        Half-plane shift of the pole region, Re s <= -alpha (every closed-loop time constant
        under 5 s, so V_sup is back at rest within the acceptance window after a fault).
    ``Tw``: 3.0 s
        Washout in front of the SVC input (its pole at -0.33 1/s leaves ``alpha`` reachable).
    ``rolloff_hz``: 3.0 Hz
        Fixed first-order low-pass in series with the washout (strictly proper controller);
        None for none.  Also the band of the reported Pade phase error.
    ``residue_fraction``: 0.05
        Plant reduction keeps the in-band modes whose residue is at least this fraction of the
        largest.
    ``max_iter``: 10
        H-inf (performance) steps of the LMI sequence.
    ``max_iter_region``: 12
        Pole-region steps of the LMI sequence.  ieee50's designs reach the region in 2 steps;
        where the region stage needs more than 12 at its current rate (ieee50-thesis: the
        reduced plants miss a loop gain, docs/design.md section 6), the LMI stops early and the
        full-model refinement takes over, instead of running 10-18 steps into a solver error
        (``fixed_order_synthesis(..., stop_when_slow=True)``; with ``refine=False`` there is no
        fallback and the stage runs to the cap).
    ``sdc_zeta``: 0.18, ``remote_zeta``: 0.20
        Targets of the residue-angle lead-lags on the local and on the remote signal (the
        design's start; ``remote_zeta=None``: no remote start).
    ``loop``: :class:`LoopSpec` with ``pade_order=4``
        The loop the design plants describe.
    """

    zeta: float = 0.12
    zeta_lost: float | None = None
    alpha: float = 0.2
    Tw: float = 3.0
    rolloff_hz: float | None = 3.0
    residue_fraction: float = 0.05
    max_iter: int = 10
    max_iter_region: int = 12
    sdc_zeta: float = 0.18
    remote_zeta: float | None = 0.20
    loop: LoopSpec = field(default_factory=lambda: replace(LOOP, pade_order=4))

    def zeta_lost_target(self, zeta: float | None = None) -> float:
        """``zeta_lost``, or ``min(zeta, ZETA_LOST_MAX)`` when it is None (``zeta``: this spec's
        unless given)."""
        zeta = self.zeta if zeta is None else zeta
        return min(zeta, ZETA_LOST_MAX) if self.zeta_lost is None else self.zeta_lost


#: The defaults of :func:`analysis.control.design.design_tiso`.
DESIGN = DesignSpec()

#: The defaults of :func:`analysis.control.design.residue_tiso`: the conventional washout and
#: the loop of :data:`LOOP` (2nd-order Pade).
RESIDUE_DESIGN = DesignSpec(Tw=CONVENTIONAL_TW, loop=LOOP)
