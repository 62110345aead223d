"""Selection of stabilizing signals by modal residues and observability (thesis sec. 2.5, 2.7).

For the critical inter-area mode :math:`\\lambda_i` of :math:`\\dot x = Ax + Bu`, :math:`y = Cx`
with the single input :math:`u = V_{sup}` of the SVC, the transfer function

.. math::
    G(s) = C(sI - A)^{-1}B = \\sum_i \\frac{C\\phi_i\\,\\psi_i B}{s - \\lambda_i}
         = \\sum_i \\frac{R_i}{s-\\lambda_i}\\qquad (2.25)

gives for each candidate output row :math:`c` the residue :math:`R_i = c\\phi_i\\,\\psi_i b` and the
modal observability :math:`|c\\phi_i|` (right eigenvectors of unit 2-norm, left ones with
:math:`\\psi_i\\phi_i = 1`; the residue does not depend on that scaling, the observability does).

Candidates (all per unit on the system base, angles in rad):

* the current magnitude :math:`|I_{pq}|` of every in-service branch, at both ends (eq. 2.16-2.24;
  parallel circuits: the first one, :func:`modelgen.outputs.branch_current`);
* bus-angle differences :math:`\\theta_a - \\theta_b` between the terminal buses of the significant
  machines of the two coherent groups of the mode;
* bus frequencies :math:`\\dot\\theta_k/\\omega_0` of every bus (derivative outputs);
* the mode-shape signal of sec. 2.7, :math:`\\sum_{a\\in A}\\theta_a - \\sum_{b\\in B}\\theta_b` over
  the two most participating machines of each group (eq. 2.26: :math:`\\theta_{93}+\\theta_{110}
  -\\theta_{137}-\\theta_{140}` in the thesis).

A candidate is *local* when every bus it reads is the SVC bus or adjacent to it, else *remote*.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np

from analysis.smallsignal.linearize import linearize
from analysis.smallsignal.modal import ModalResult, Mode, ModeNotFound, modal_analysis, select_mode
from analysis.steady.devices import device_bus, svc_input
from analysis.steady.operating_point import OperatingPoint
from cases.errors import BadInputError
from modelgen.network import branch_admittances
from modelgen.outputs import OutputSignal, angle_combination, branch_current, branch_power, bus_frequency

__all__ = ["SignalCandidate", "SignalRanking", "find_critical_mode", "match_mode", "mode_mac", "candidate_signals",
           "mode_shape_signal", "rank_signals", "ranking_table", "CRITICAL_BAND_HZ"]

log = logging.getLogger(__name__)

CRITICAL_BAND_HZ = (0.2, 0.35)


@dataclass
class SignalCandidate:
    """One ranked output: residue :math:`R_i` (per unit of V_sup input) and :math:`|c\\phi_i|`."""

    name: str
    kind: str                 # "current", "power", "angle", "frequency", "mode-shape"
    local: bool
    buses: tuple[int, ...]
    residue: complex
    observability: float

    def as_dict(self) -> dict:
        return {"name": self.name, "kind": self.kind, "local": self.local, "buses": list(self.buses),
                "residue": [self.residue.real, self.residue.imag], "residue_abs": abs(self.residue),
                "residue_angle_deg": math.degrees(np.angle(self.residue)),
                "observability": self.observability}


@dataclass
class SignalRanking:
    mode: Mode
    input_name: str
    controllability: complex
    candidates: list[SignalCandidate]          # sorted by |residue|, largest first
    notes: list[str] = field(default_factory=list)

    def best(self, local: bool, kind: str | None = None, measured_at: int | None = None) -> SignalCandidate:
        """Highest-ranked candidate; ``measured_at=bus`` keeps only branch currents leaving that
        bus (what the PMU at the SVC bus measures: the thesis's local signal is I44-45)."""
        for c in self.candidates:
            if c.local == local and (kind is None or c.kind == kind) and \
                    (measured_at is None or c.name.startswith((f"I{measured_at}-", f"P{measured_at}-"))):
                return c
        raise BadInputError(f"no {'local' if local else 'remote'} candidate of kind {kind}"
                            + (f" measured at bus {measured_at}" if measured_at is not None else ""))

    def get(self, name: str) -> SignalCandidate:
        for c in self.candidates:
            if c.name == name:
                return c
        raise BadInputError(f"signal {name!r} is not among the ranked candidates")


def find_critical_mode(result: ModalResult, mode_hz: float | None = None,
                       band_hz: tuple[float, float] = CRITICAL_BAND_HZ) -> Mode:
    """The critical inter-area mode: least-damped inter-area mode in ``band_hz``
    (:func:`~analysis.smallsignal.modal.select_mode`).

    With ``mode_hz`` the oscillatory mode (of any kind) nearest that frequency is returned instead.
    Raises :class:`~analysis.smallsignal.modal.ModeNotFound` when the band holds no inter-area mode
    (the message lists the nearest; ``--mode-hz`` picks one).
    """
    if mode_hz is not None:
        if not mode_hz > 0:
            raise BadInputError(f"--mode-hz = {mode_hz}, must be > 0 Hz")
        return select_mode(result, kind=None, near_hz=mode_hz)
    try:
        return select_mode(result, band_hz=band_hz)
    except ModeNotFound as exc:
        raise ModeNotFound(f"{exc}; give --mode-hz") from None


def mode_mac(a: Mode, b: Mode) -> float:
    """Modal assurance criterion of two modes' machine-speed shapes (1: same swing pattern)."""
    labels = sorted(set(a.shape) | set(b.shape))
    x = np.array([a.shape.get(lab, 0.0) for lab in labels])
    y = np.array([b.shape.get(lab, 0.0) for lab in labels])
    den = float(np.vdot(x, x).real * np.vdot(y, y).real)
    return abs(np.vdot(x, y)) ** 2 / den if den > 0 else 0.0


def match_mode(result: ModalResult, reference: Mode) -> Mode:
    """The electromechanical mode of ``result`` (e.g. a closed loop) with the same shape as
    ``reference`` (e.g. the open-loop critical mode): largest modal assurance criterion
    :math:`|a^H b|^2 / (\\|a\\|^2 \\|b\\|^2)` between the machine-speed shapes.

    A damping controller moves the critical eigenvalue and may shift it out of the critical
    band; its swing pattern is what identifies it.  Raises ``ValueError`` when no mode of
    ``result`` shares a machine with ``reference``.
    """
    mac = lambda m: mode_mac(reference, m)  # noqa: E731
    cands = [(mac(m), m) for m in result.electromechanical()]
    if not cands or max(c[0] for c in cands) <= 0:
        raise BadInputError(f"no electromechanical mode shares a machine with the reference mode "
                            f"at {reference.freq_hz:.3f} Hz")
    return max(cands, key=lambda c: c[0])[1]


def _bus_of(machine: str) -> int:
    return int(machine.lstrip("G"))


def mode_shape_signal(mode: Mode, per_group: int = 2) -> OutputSignal:
    """Eq. 2.26: sum of bus angles of the ``per_group`` most participating machines of group 1
    minus those of group 2 (group with the most participating machine first)."""
    g1, g2 = mode.groups
    if len(g1) < per_group or len(g2) < per_group:
        raise BadInputError(f"mode at {mode.freq_hz:.3f} Hz has groups {g1} / {g2}: fewer than {per_group} "
                            "significant machines in a group")
    top = lambda g: sorted(g, key=lambda lab: -mode.participation.get(lab, 0.0))[:per_group]  # noqa: E731
    a, b = top(g1), top(g2)
    if max(mode.participation.get(x, 0) for x in b) > max(mode.participation.get(x, 0) for x in a):
        a, b = b, a
    coeffs = {**{_bus_of(x): 1.0 for x in a}, **{_bus_of(x): -1.0 for x in b}}
    return angle_combination(coeffs)


def candidate_signals(op: OperatingPoint, mode: Mode, n_angle: int = 4):
    """``[(OutputSignal, kind, buses)]`` for every candidate of the module docstring."""
    case = op.case
    br = branch_admittances(case)
    num = case.buses["number"]
    out, seen = [], set()
    for f, t in zip(num[br.f], num[br.t]):
        f, t = int(f), int(t)
        for p, q in ((f, t), (t, f)):
            if (p, q) not in seen:
                seen.add((p, q))
                out.append((branch_current(case, p, q), "current", (p, q)))
                out.append((branch_power(case, p, q), "power", (p, q)))
    g1, g2 = mode.groups
    for a in g1[:n_angle]:
        for b in g2[:n_angle]:
            ba, bb = _bus_of(a), _bus_of(b)
            out.append((angle_combination({ba: 1.0, bb: -1.0}, name=f"th{ba}-th{bb}"), "angle", (ba, bb)))
    omega0 = 2 * math.pi * case.frequency_hz
    for b in num:
        out.append((bus_frequency(int(b), omega0), "frequency", (int(b),)))
    try:
        sig = mode_shape_signal(mode)
        buses = tuple(int(n[1:].split(".")[0]) for n in sig.variables[::2])
        out.append((sig, "mode-shape", buses))
    except ValueError as exc:
        log.warning("no mode-shape signal: %s", exc)
    return out


def _neighbours(case, bus: int) -> set[int]:
    br = branch_admittances(case)
    num = case.buses["number"]
    nb = {bus}
    for f, t in zip(num[br.f], num[br.t]):
        if int(f) == bus:
            nb.add(int(t))
        elif int(t) == bus:
            nb.add(int(f))
    return nb


def rank_signals(op: OperatingPoint, mode_hz: float | None = None, input_name: str | None = None,
                 extra: list[tuple[OutputSignal, str, tuple]] = ()) -> SignalRanking:
    """Residues and observabilities of all candidates for the critical mode (eq. 2.25).

    ``input_name``: the controlled input, default the supplementary input of the case's only SVC
    (:func:`analysis.steady.devices.svc_input`); locality is judged from that device's bus."""
    if input_name is None:
        input_name = svc_input(op)
    if input_name not in op.system.u_index:
        raise BadInputError(f"input {input_name!r} is not an exogenous input of {op.label}")
    lin0 = linearize(op, [input_name])
    res = modal_analysis(lin0)
    mode = find_critical_mode(res, mode_hz)
    cands = candidate_signals(op, mode) + list(extra)
    lin = linearize(op, [input_name], [c[0] for c in cands])
    i = mode.index
    phi, psi = res.right[:, i], res.left[i]
    obs = lin.C @ phi
    ctr = complex(psi @ lin.B[:, 0])
    svc_bus = device_bus(op, input_name.partition(".")[0])
    local_set = _neighbours(op.case, svc_bus)
    rows = [SignalCandidate(sig.name, kind, bool(buses) and all(b in local_set for b in buses), tuple(buses),
                            complex(obs[k] * ctr), float(abs(obs[k])))
            for k, (sig, kind, buses) in enumerate(cands)]
    rows.sort(key=lambda r: -abs(r.residue))
    notes = [f"critical mode {mode.freq_hz:.3f} Hz, {mode.damping * 100:.2f} %, "
             f"{', '.join(mode.groups[0][:4])} vs {', '.join(mode.groups[1][:4])}",
             f"local = reads only buses {sorted(local_set)}"]
    return SignalRanking(mode, input_name, ctr, rows, notes)


def ranking_table(rk: SignalRanking, n_remote: int = 8, n_local: int = 4) -> list[str]:
    """Lines of a Table-2.2-like listing: best remote and best local candidates."""
    lines = [f"{'signal':>16} {'kind':>10} {'residue':>24} {'|R|':>9} {'angle deg':>9} {'|c phi|':>9}"]

    def row(c):
        r = c.residue
        return (f"{c.name + (' (local)' if c.local else ''):>16} {c.kind:>10} "
                f"{r.real:+10.5f} {r.imag:+10.5f}j {abs(r):9.5f} {math.degrees(np.angle(r)):9.1f} "
                f"{c.observability:9.5f}")
    lines += [row(c) for c in [c for c in rk.candidates if not c.local][:n_remote]]
    lines += [row(c) for c in [c for c in rk.candidates if c.local][:n_local]]
    try:
        ms = rk.best(local=False, kind="mode-shape")
        rank = rk.candidates.index(ms) + 1
        lines.append(f"mode-shape signal {ms.name}: rank {rank} of {len(rk.candidates)}")
        lines.append(row(ms))
    except ValueError:
        pass
    return lines
