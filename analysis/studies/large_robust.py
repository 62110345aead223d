"""A robust multi-plant fixed-order SDC for one SVC of a large system (issue 14, item 4, last part).

The coordinated residue-angle lead-lags of :func:`analysis.studies.large_study.design_sdcs` are
tuned at one operating point.  Here the SDC of the best-ranked SVC (the first of
``LargeDesign.coordinated.sdcs``) is redesigned for several operating points at once, never
forming the dense state matrix of the whole system:

1. **Operating points** (:func:`scaled_load_case`): the base case and the case with every bus's
   active and reactive load and every non-slack bus's active generation multiplied by one factor,
   the power flow re-solved (the slack bus takes the balance and the change of losses).
2. **Modal plant per operating point** (:func:`modal_plant`).  With the other SDCs' loops closed
   (:func:`analysis.studies.large_system.closed_loop_pencil`, their 100 ms Pade delays inside),
   the band modes of the pencil (shift-invert Arnoldi, :func:`~analysis.studies.large_system.
   sparse_modes`) give the residues :math:`R_i` from the SVC's :math:`V_{sup}` to its wide-area
   angle signal.  **Truncation rule**: the modes with frequency in ``keep_hz`` (a factor 1.6 either
   side of the critical mode, :func:`analysis.control.design.keep_band`) whose :math:`|R_i|` is at
   least ``fraction`` of the largest there are kept exactly,

   .. math::
       G_m(s) = \\sum_{i\\,\\mathrm{kept}} \\frac{R_i}{s - \\lambda_i} + \\frac{\\bar R_i}{s - \\bar\\lambda_i}
       + \\sum_k \\frac{r_k}{s + a_k},

   and every other mode (in the band or not) is lumped into the last sum, fixed real poles
   :math:`a_k` (:data:`analysis.control.design.REMAINDER_POLES`) whose residues :math:`r_k` are one
   linear least-squares fit of :math:`G(j\\omega) - \\sum_{kept}` over ``fit_hz``.  The exact
   transfer function :math:`G(j\\omega) = h\\,(j\\omega E - J)^{-1} b` comes from one sparse LU per
   frequency (:func:`sparse_transfer`).  The residual reported is the largest
   :math:`|G_m - G|` over a separate grid of 0.1-2 Hz, relative to :math:`\\max |G|` there.
   The remote delay is a Pade approximant in series with the output.
3. **Synthesis**: :func:`optim.fixed_order.fixed_order_synthesis` (the ICO LMIs, pole region
   only: every closed-loop pole of every modal plant in the cone :math:`\\zeta \\ge \\zeta_{min}`
   and :math:`\\mathrm{Re}\\,s \\le -\\alpha`), started from the SVC's lead-lag stages; the washout
   of the lead-lag is a fixed block in front of :math:`V_{sup}`.  When the LMI fails, the
   eigenvalue refinement :func:`optim.refine.refine_controller` on the same modal plants runs
   instead (``RobustDesign.method`` says which ran).
4. **Verification on the full sparse closed-loop pencil** at every operating point: the three SDCs
   (the robust one in place of the lead-lag) closed with their delays, the band modes recomputed,
   the critical mode matched by MAC to the base case's open-loop eigenvector, the largest real part
   of the band reported (no right-half-plane eigenvalue in 0.1-2 Hz is accepted).
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from cases.errors import BadInputError, NumericalFailure
from optim.plant import Plant

__all__ = ["LOAD_FACTOR", "scaled_load_case", "sparse_transfer", "ModalPlant", "modal_plant", "OpResult",
           "RobustDesign", "design_robust_sdc", "robust_table"]

log = logging.getLogger(__name__)

#: Load level of the second operating point (every load and non-slack generation times this).  On
#: ACTIVSg2000 1.05 does not converge in the power flow from the stored voltages; at 1.03 and 0.9 the
#: power flow converges but EXAC2 AVR1079 cannot be initialized (its field current limiter holds the
#: gate below the V_FE the point needs; the ``widen`` option covers output limits only); 0.95 works.
LOAD_FACTOR = 0.95


def scaled_load_case(case, factor: float):
    """The case with every load and every non-slack bus's generation scaled by ``factor``.

    :math:`P_L, Q_L \\to f P_L, f Q_L` at every bus, :math:`P_G \\to f P_G` at every bus but the
    slack, which takes the balance (and the change of losses) in the power flow.  Voltage set
    points, shunts and the network are unchanged.

    Parameters
    ----------
    case : Case
    factor : float
        Load level (> 0).

    Returns
    -------
    Case
        Named ``<name>@load<factor>``.
    """
    if not (np.isfinite(factor) and factor > 0):
        raise BadInputError(f"scaled_load_case: factor = {factor!r}, must be a finite number > 0")
    b = case.buses
    slack = np.asarray(b["kind"]) == 1
    p_gen = np.where(slack, b["p_gen"], factor * np.asarray(b["p_gen"], float))
    buses = b.replace(p_load=factor * np.asarray(b["p_load"], float), q_load=factor * np.asarray(b["q_load"], float),
                      p_gen=p_gen)
    return case.replace(buses=buses, name=f"{case.name}@load{factor:g}")


def sparse_transfer(jz, mass, b, h, freqs_hz) -> np.ndarray:
    """:math:`G(j\\omega) = h\\,(j\\omega E - J)^{-1} b` by one sparse LU per frequency.

    Parameters
    ----------
    jz : sparse matrix, shape (n, n)
        DAE Jacobian :math:`J` (a closed-loop pencil's, :func:`~analysis.studies.large_system.closed_loop_pencil`).
    mass : ndarray, shape (n,)
        :math:`E = \\mathrm{diag}(mass)`.
    b : array_like, shape (n,)
        Input column.
    h : array_like, shape (n,)
        Output row.
    freqs_hz : array_like
        Frequencies (Hz).

    Returns
    -------
    ndarray of complex, shape (n_freq,)
    """
    J = sp.csc_matrix(jz, dtype=complex)
    n = J.shape[0]
    bv, hv = np.asarray(b, complex).reshape(-1), np.asarray(h, complex).reshape(-1)
    if bv.size != n or hv.size != n or np.asarray(mass).size != n:
        raise BadInputError(f"sparse_transfer: J is {J.shape}, b has {bv.size}, h {hv.size}, mass "
                            f"{np.asarray(mass).size} entries")
    E = sp.diags(np.asarray(mass, float)).astype(complex)
    out = np.empty(np.size(freqs_hz), complex)
    for q, f in enumerate(np.atleast_1d(freqs_hz)):
        try:
            lu = spla.splu(sp.csc_matrix(2j * np.pi * f * E - J))
        except RuntimeError as exc:
            raise NumericalFailure(f"sparse_transfer: j omega E - J singular at {f:g} Hz ({exc})") from exc
        out[q] = hv @ lu.solve(bv)
    return out


@dataclass
class ModalPlant:
    """The reduced modal plant of one operating point (module docstring, step 2)."""

    plant: Plant                       # V_sup -> signal (no delay), strictly proper
    eigenvalues: np.ndarray            # kept modes (imag > 0)
    residues: np.ndarray               # their residues
    critical: complex                  # the critical mode's eigenvalue
    remainder_poles: tuple
    remainder_residues: np.ndarray
    check_hz: np.ndarray               # the error grid (0.1-2 Hz, not the fit grid)
    exact: np.ndarray                  # G(j w) by sparse solves on check_hz
    modal: np.ndarray                  # G_m(j w) on check_hz
    band_modes: int                    # modes of the band the residues were taken from
    seconds: float = 0.0

    @property
    def relative_error(self) -> float:
        """:math:`\\max |G_m - G| / \\max |G|` over ``check_hz``."""
        return float(np.max(np.abs(self.modal - self.exact)) / np.max(np.abs(self.exact)))

    def error_at(self, freq_hz: float) -> float:
        """:math:`|G_m - G| / |G|` at the grid point nearest ``freq_hz``."""
        q = int(np.argmin(np.abs(self.check_hz - freq_hz)))
        return float(abs(self.modal[q] - self.exact[q]) / abs(self.exact[q]))


def _modal_blocks(lam, R):
    """Real realization of :math:`\\sum R_i/(s-\\lambda_i) + \\bar R_i/(s-\\bar\\lambda_i)`: per mode
    :math:`\\xi = a + jb`, :math:`\\dot\\xi = \\lambda\\xi + u`, :math:`y = 2\\,\\mathrm{Re}(R\\xi)`."""
    n = 2 * len(lam)
    A, B, C = np.zeros((n, n)), np.zeros((n, 1)), np.zeros((1, n))
    for i, (l_, r) in enumerate(zip(lam, R)):
        j = 2 * i
        A[j:j + 2, j:j + 2] = [[l_.real, -l_.imag], [l_.imag, l_.real]]
        B[j, 0] = 1.0
        C[0, j:j + 2] = [2 * r.real, -2 * r.imag]
    return A, B, C


def modal_plant(sm, b, h, critical_position: int, *, keep_hz, fraction: float = 0.05,
                fit_hz=(0.02, 10.0), n_fit: int = 30, check_hz=(0.1, 2.0), n_check: int = 20,
                input_name: str = "Vsup", output_name: str = "y") -> ModalPlant:
    """The truncated modal model of :math:`h (sE - J)^{-1} b` (module docstring, step 2).

    Parameters
    ----------
    sm : analysis.studies.large_system.SparseModes
        Band modes of the pencil ``(sm.jz, sm.mass)``, the loop's other controllers inside.
    b, h : array_like, shape (n,)
        Input column (the SVC's V_sup) and output row (its signal) of that pencil.
    critical_position : int
        Pencil position of the critical mode (always kept).
    keep_hz : (float, float)
        Band of the exactly kept modes.
    fraction : float
        Kept: :math:`|R_i| \\ge` ``fraction`` :math:`\\max_{keep} |R|`.
    fit_hz, n_fit : (float, float), int
        Log grid of the remainder fit.
    check_hz, n_check : (float, float), int
        Linear grid (cell midpoints) of the reported error, apart from the fit's log grid.
    input_name, output_name : str
        Signal names of the plant.

    Returns
    -------
    ModalPlant
    """
    from analysis.control.design import REMAINDER_POLES
    t = time.perf_counter()
    lam = sm.pencil.eigenvalues
    if not 0 <= critical_position < lam.size:
        raise BadInputError(f"modal_plant: critical position {critical_position} not among {lam.size} band modes")
    R = sm.residues.residues(np.asarray(h, float).reshape(1, -1), np.asarray(b, float).reshape(-1, 1))[:, 0, 0]
    f = lam.imag / (2 * np.pi)
    inband = (f >= keep_hz[0]) & (f <= keep_hz[1])
    top = np.abs(R[inband]).max() if inband.any() else abs(R[critical_position])
    keep = inband & (np.abs(R) >= fraction * top)
    keep[critical_position] = True
    A1, B1, C1 = _modal_blocks(lam[keep], R[keep])

    def kept(freqs):
        s = 2j * np.pi * np.asarray(freqs)[:, None]
        return np.sum(R[keep] / (s - lam[keep]) + np.conj(R[keep]) / (s - np.conj(lam[keep])), axis=1)

    ff = np.geomspace(*fit_hz, n_fit)
    rem = sparse_transfer(sm.jz, sm.mass, b, h, ff) - kept(ff)
    poles = np.asarray(REMAINDER_POLES, float)
    basis = 1.0 / (2j * np.pi * ff[:, None] + poles[None, :])
    M = np.vstack([basis.real, basis.imag])
    r = np.linalg.lstsq(M, np.concatenate([rem.real, rem.imag]), rcond=None)[0]
    A = np.block([[A1, np.zeros((A1.shape[0], poles.size))], [np.zeros((poles.size, A1.shape[0])), np.diag(-poles)]])
    B = np.vstack([B1, np.ones((poles.size, 1))])
    C = np.hstack([C1, r.reshape(1, -1)])
    P = Plant(A, B, C, [[0.0]], [input_name], [output_name])
    step = (check_hz[1] - check_hz[0]) / n_check
    fc = check_hz[0] + step * (np.arange(n_check) + 0.5)
    exact = sparse_transfer(sm.jz, sm.mass, b, h, fc)
    sc = 2j * np.pi * fc[:, None]
    modal = kept(fc) + np.sum(r / (sc + poles[None, :]), axis=1)
    return ModalPlant(P, lam[keep], R[keep], complex(lam[critical_position]), tuple(poles), r, fc, exact, modal,
                      int(lam.size), time.perf_counter() - t)


@dataclass
class OpResult:
    """One operating point of :func:`design_robust_sdc`."""

    label: str
    load_factor: float
    open_loop: object                  # Mode: the critical mode, open loop
    lead_lag: object                   # Mode: with the three coordinated lead-lags
    robust: object                     # Mode: with the robust SDC in place of the first lead-lag
    modal: ModalPlant
    lead_lag_max_real: float
    robust_max_real: float
    robust_min_damping: float          # least-damped band mode with the robust SDC
    lead_lag_min_damping: float
    reduced_damping: float = float("nan")   # the critical mode's damping on the modal plant's loop
    mac: dict = field(default_factory=dict)
    robust_band: np.ndarray = field(default_factory=lambda: np.zeros(0, complex))   # every band eigenvalue


@dataclass
class RobustDesign:
    """What :func:`design_robust_sdc` found: the controller, its verification, the timing."""

    controller: object                 # optim.controller.Controller: series(K, washout), signal -> V_sup
    core: object                       # K without the washout
    svc: str
    signal: str
    method: str                        # "lmi" or "refine (LMI failed: ...)"
    zeta: float
    ops: list[OpResult]
    seconds: dict
    synthesis: dict = field(default_factory=dict)


def _padded(v, n):
    out = np.zeros(n)
    out[:np.size(v)] = np.asarray(v, float).reshape(-1)
    return out


def design_robust_sdc(design, ops, *, load_factors=None, zeta: float | None = None, delay_s: float = 0.1,
                      pade_order: int = 2, k: int = 30, fraction: float = 0.05, alpha: float = 0.02,
                      max_iter_region: int = 60, say=None) -> RobustDesign:
    """The robust SDC of the first coordinated SVC over ``ops`` (module docstring).

    Parameters
    ----------
    design : analysis.studies.large_study.LargeDesign
        The coordinated design at ``ops[0]``.
    ops : sequence of OperatingPoint
        Operating points of the same system, ``ops[0]`` the one ``design`` was made at.
    load_factors : sequence of float, optional
        Their load levels (for the report); default 1 for the first, nan for the others.
    zeta : float, optional
        Damping wanted for the critical mode at every operating point (the pole region's cone);
        default the coordinated lead-lag's closed-loop damping of that mode, rounded up to 0.5 points.
    delay_s, pade_order : float, int
        Delay of every measured signal and its Pade order.
    k : int
        Eigenvalues per shift of the sparse analyses.
    fraction : float
        Truncation rule of :func:`modal_plant`.
    alpha : float
        Half-plane shift of the pole region (1/s); below the washout's 1/Tw.
    max_iter_region : int
        Steps of the LMI's pole-region stage.
    say : callable, optional
        Progress messages.

    Returns
    -------
    RobustDesign

    Raises
    ------
    NumericalFailure
        When a verified closed loop has a band eigenvalue in the right half plane.
    """
    from analysis.control.closed_loop import signal_from_name
    from analysis.control.design import _lead_lags, keep_band
    from analysis.studies.large_system import _match_mac, closed_loop_pencil, output_rows, sparse_modes
    from optim.controller import Controller, closed_loop
    from optim.fixed_order import fixed_order_synthesis, with_output_filter
    from optim.lmi import PoleRegion, SynthesisError
    from optim.plant import pade, series, washout
    say = say or (lambda msg: None)
    ops = list(ops)
    if len(ops) < 1:
        raise BadInputError("design_robust_sdc: no operating point")
    factors = list(load_factors) if load_factors is not None else [1.0] + [float("nan")] * (len(ops) - 1)
    cd = design.coordinated
    sdc0, others = cd.sdcs[0], list(cd.sdcs[1:])
    base = design.open_loop
    crit_pos = design.positions[cd.targets[0]]
    if zeta is None:
        zeta = float(np.ceil(200 * cd.closed_modes[cd.targets[0]].damping) / 200)
    name = f"{sdc0.svc}.Vsup"
    secs = {"reduction": 0.0, "synthesis": 0.0, "verification": 0.0, "comparison": 0.0}
    per_op = []
    for q, op in enumerate(ops):
        t = time.perf_counter()
        s = op.system
        if q == 0:
            jz, ju, open_sm = base.jz, base.ju, base
        else:
            jz, ju = s.jacobian(op.z0, op.u0)
            open_sm = None
        rows = [output_rows(op, [signal_from_name(op.case, d.signal, s)])[0] for d in cd.sdcs]
        J, mass, names = closed_loop_pencil(op, jz, ju, list(zip(others, rows[1:])), delay_s=delay_s,
                                            pade_order=pade_order)
        sm = sparse_modes(J, mass, names, s.machine_ports(), k=k, label=f"{op.label}: other SDCs closed")
        pos, mac = _match_mac(sm, base, crit_pos)
        b = _padded(sp.csc_matrix(ju)[:, [s.u_index[name]]].toarray(), J.shape[0])
        h = _padded(rows[0], J.shape[0])
        mp = modal_plant(sm, b, h, pos, keep_hz=keep_band(sm.pencil.eigenvalues[pos].imag / (2 * np.pi)),
                         fraction=fraction, input_name=name, output_name=sdc0.signal)
        secs["reduction"] += time.perf_counter() - t
        say(f"{op.label}: modal plant of {mp.eigenvalues.size} kept modes (of {mp.band_modes}) + "
            f"{len(mp.remainder_poles)} remainder poles; error over 0.1-2 Hz {100 * mp.relative_error:.2f} % "
            f"of max |G|; critical {sm.mode(pos).freq_hz:.3f} Hz (MAC {mac:.2f}); {time.perf_counter() - t:.1f} s")
        per_op.append({"op": op, "jz": jz, "ju": ju, "rows": rows, "open_sm": open_sm, "modal": mp})

    t = time.perf_counter()
    wash = washout(sdc0.Tw)
    delayed = [series(d["modal"].plant, pade(delay_s, pade_order)) if delay_s > 0 else d["modal"].plant
               for d in per_op]
    plants = [with_output_filter(p, wash, 1) for p in delayed]
    K0 = _lead_lags(sdc0)
    region = PoleRegion(zeta_min=zeta, alpha=alpha)
    synth: dict = {"zeta_min": zeta, "alpha": alpha, "start": {"K": sdc0.K, "T1": sdc0.T1, "T2": sdc0.T2,
                                                                "stages": sdc0.stages}}
    try:
        K, rep = fixed_order_synthesis(plants, 1, 1, K0, region, performance=False,
                                       max_iter_region=max_iter_region)
        method = "lmi"
        synth.update(iterations_region=rep.iterations_region, n_solves=len(rep.solve_times_s),
                     region_history=list(rep.slack_history), reduced_min_damping=list(rep.min_damping))
    except (SynthesisError, ArithmeticError) as exc:
        from optim.refine import ModeTargets, refine_controller
        log.warning("robust SDC: the LMI failed (%s); eigenvalue refinement on the modal plants", exc)
        fc = [d["modal"].critical.imag / (2 * np.pi) for d in per_op]
        targets = [ModeTargets(zeta=zeta, band_hz=(min(fc) / 1.05, max(fc) * 1.05), alpha=alpha) for _ in plants]
        res = refine_controller(plants, K0, targets)
        K, method = res.controller, f"refine (LMI failed: {exc})"
        synth.update(refine_worst=[float(w) for w in res.worst], refine_message=res.message,
                     refine_iterations=res.iterations)
    secs["synthesis"] = time.perf_counter() - t
    c = Controller.from_plant(series(K.as_plant(), wash))
    full = Controller(c.A, c.B, c.C, c.D, [sdc0.signal], [name],
                      f"robust SDC of {sdc0.svc} ({method}) over {len(ops)} operating points, zeta_min {zeta}")
    say(f"synthesis ({method}): order {K.order} + washout, {secs['synthesis']:.1f} s")

    results = []
    for q, (d, fct) in enumerate(zip(per_op, factors)):
        op, s = d["op"], d["op"].system
        mp = d["modal"]
        red = closed_loop(plants[q], K)[1]
        red_crit = red[np.argmin(np.abs(red - mp.critical))]
        t = time.perf_counter()           # the comparison: open loop and the three lead-lags
        open_sm = d["open_sm"] or sparse_modes(d["jz"], s.mass, s.z_names, s.machine_ports(), ju=d["ju"], k=k,
                                               label=f"{op.label} open loop")
        o_pos, o_mac = _match_mac(open_sm, base, crit_pos)
        if q == 0:
            ll = cd.closed
        else:
            J, mass, names = closed_loop_pencil(op, d["jz"], d["ju"], list(zip(cd.sdcs, d["rows"])),
                                                delay_s=delay_s, pade_order=pade_order)
            ll = sparse_modes(J, mass, names, s.machine_ports(), k=k, label=f"{op.label}: lead-lags")
        secs["comparison"] += time.perf_counter() - t
        t = time.perf_counter()           # the verification of the robust SDC
        J, mass, names = closed_loop_pencil(op, d["jz"], d["ju"], [(full, d["rows"][0])]
                                            + list(zip(others, d["rows"][1:])), delay_s=delay_s,
                                            pade_order=pade_order)
        rb = sparse_modes(J, mass, names, s.machine_ports(), k=k, label=f"{op.label}: robust SDC")
        l_pos, l_mac = _match_mac(ll, base, crit_pos)
        r_pos, r_mac = _match_mac(rb, base, crit_pos)
        r = OpResult(op.label, fct, open_sm.mode(o_pos), ll.mode(l_pos), rb.mode(r_pos), mp,
                     float(ll.pencil.eigenvalues.real.max()), float(rb.pencil.eigenvalues.real.max()),
                     min(m.damping for m in rb.result.modes), min(m.damping for m in ll.result.modes),
                     float(-red_crit.real / abs(red_crit)), {"open": o_mac, "lead_lag": l_mac, "robust": r_mac},
                     rb.pencil.eigenvalues.copy())
        secs["verification"] += time.perf_counter() - t
        results.append(r)
        say(f"{op.label}: critical mode {100 * r.open_loop.damping:.2f} % open, {100 * r.lead_lag.damping:.2f} % "
            f"lead-lags, {100 * r.robust.damping:.2f} % robust ({100 * r.reduced_damping:.2f} % on the modal "
            f"plant); max Re in the band {r.robust_max_real:.3g} 1/s")
        if r.robust_max_real > 1e-6:
            raise NumericalFailure(f"robust SDC: the full closed loop at {op.label} has a band eigenvalue with "
                                   f"Re = {r.robust_max_real:.3g} 1/s > 0")
    secs["total"] = secs["reduction"] + secs["synthesis"] + secs["verification"]
    return RobustDesign(full, K, sdc0.svc, sdc0.signal, method, zeta, results, secs, synth)


def robust_table(rd: RobustDesign) -> list[str]:
    """Markdown lines: per operating point the critical mode open loop, with the lead-lags and with
    the robust SDC (full sparse pencil), the modal plant's size and error, and the design time."""
    L = [f"Robust SDC of {rd.svc} on {rd.signal} ({rd.method}; pole region zeta >= {rd.zeta:g}; "
         f"order {rd.core.order} + washout)", "",
         "| op | load | critical mode open loop | lead-lags | robust (full pencil) | robust (modal plant) | "
         "kept modes | modal error 0.1-2 Hz | max Re band, robust (1/s) | least-damped band mode, lead-lags / robust |",
         "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rd.ops:
        L.append(f"| {r.label} | {r.load_factor:g} | "
                 f"{100 * r.open_loop.damping:.2f} % @ {r.open_loop.freq_hz:.3f} Hz | "
                 f"{100 * r.lead_lag.damping:.2f} % @ {r.lead_lag.freq_hz:.3f} Hz | "
                 f"{100 * r.robust.damping:.2f} % @ {r.robust.freq_hz:.3f} Hz | {100 * r.reduced_damping:.2f} % | "
                 f"{r.modal.eigenvalues.size} of {r.modal.band_modes} | {100 * r.modal.relative_error:.2f} % | "
                 f"{r.robust_max_real:.3g} | {100 * r.lead_lag_min_damping:.2f} / {100 * r.robust_min_damping:.2f} % |")
    sc = rd.seconds
    L += ["", f"Design time: reduction {sc['reduction']:.1f} s, synthesis {sc['synthesis']:.1f} s, verification "
              f"{sc['verification']:.1f} s (total {sc['total']:.1f} s; the open-loop and lead-lag comparison "
              f"{sc['comparison']:.1f} s more)."]
    return L
