"""N-1 small-signal screen of a closed loop: branch trips through Dask, rows written as they finish.

For every branch outage the screen rebuilds the operating point of the case with that branch out
of service (power flow, system build, initialization), linearizes it, closes the supplementary
damping loops (:func:`analysis.studies.large_system.closed_loop_pencil`: the lead-lag SDCs with
a Pade delay on each measured signal) and computes, open and closed loop, the eigenvalues of the
sparse descriptor pencil nearest the base case's critical modes
(:func:`analysis.smallsignal.modal.eigs_near`: shift-invert Arnoldi, ``k`` eigenvalues at each
shift, never the whole band).  The shift of target i is its base-case eigenvalue
:math:`\\lambda_i` plus :data:`SHIFT_OFFSET` (so that the base case itself does not factorize a
singular :math:`J - \\sigma E`).  The outage's mode i is the one of the ``k`` found with the
largest modal assurance criterion against the base case's eigenvector of mode i on the
differential states (the grid's states; the closed loop's controller states are left out),

.. math::
    \\mathrm{MAC} = \\frac{|\\phi_{base}^H \\phi|^2}{\\|\\phi_{base}\\|^2\\,\\|\\phi\\|^2},

the base case's eigenvectors being computed once per worker process (the first task a worker
runs, :func:`_base_reference`).

A row (JSON object, one per line of a JSONL file; :data:`ROW_STATUSES`):
``outage`` (``"<from>-<to>(<circuit>)"``, or ``"base"`` for the intact network, always
screened first), ``status`` (``stable``/``unstable`` judge only the eigenvalues found near the
shifts: a screen, not the band scan of :func:`analysis.studies.large_system.sparse_modes`),
``detail``, per target the matched open- and closed-loop mode (eigenvalue, damping, frequency,
MAC), ``cl_critical_min_damping`` (the least damping of the
matched closed-loop critical modes), ``ol_min_damping``/``cl_min_damping`` (over every
oscillatory eigenvalue found near the shifts), ``seconds`` and the worker's pid and peak RSS.
Rows are appended and flushed as each task finishes; a rerun reads the file and skips the
outages already there (every status but ``error``, an unexpected exception, is final); a last
line cut short by a killed run is dropped (the file is truncated to its last complete line,
logged); a broken line elsewhere is refused, naming the file and line.

An outage names a branch by its two buses (either order) and a circuit: the ordinal ("1", "2",
...) of the in-service branch among the case's branch rows joining the two buses, in table
order.  Every outage is resolved on the base case before the screen starts; one that names no
such branch is refused (:class:`~cases.errors.BadInputError`) with its name.  A trip that splits
the network is the row status ``islanded`` (the buses cut off from the slack named), found by
the connected components of the in-service branches, before any power flow.

Dask: :func:`run_screen` starts a ``LocalCluster`` of ``n_workers`` single-threaded worker
processes on 127.0.0.1 (BLAS threads 1 through ``distributed.nanny.pre-spawn-environ``) or joins
the scheduler at ``scheduler``; tasks carry only the :class:`ScreenSpec` (paths, SDC parameters,
target eigenvalues) and one :class:`Outage`; each worker builds the case once
(:class:`CaseSource`, cached per process) and keeps it.
"""
from __future__ import annotations

import json
import logging
import os
import resource
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.sparse.csgraph import connected_components

from analysis.control.closed_loop import signal_from_name
from analysis.control.conventional_sdc import LeadLagSDC
from analysis.smallsignal.linearize import SingularJacobianError
from analysis.smallsignal.modal import damping_ratio, eigs_near
from analysis.steady.operating_point import InitializationError, operating_point
from analysis.steady.powerflow import PowerFlowDivergence
from analysis.studies.large_system import closed_loop_pencil, output_rows
from cases.errors import BadInputError, NumericalFailure
from cases.model import Case

__all__ = ["Outage", "CaseSource", "ModeTarget", "ScreenSpec", "ScreenResult", "resolve_outages", "screen_outage",
           "run_screen", "read_rows", "spec_to_json", "psse_line_outages", "psse_line_records", "peak_rss_mib",
           "ROW_STATUSES", "SHIFT_OFFSET"]

log = logging.getLogger(__name__)

#: Row statuses; every one but ``error`` is final (a rerun skips the outage).
ROW_STATUSES = {
    "stable": "every eigenvalue found near the critical modes, closed loop, has Re < 1e-6",
    "unstable": "a closed-loop eigenvalue found near the critical modes has Re >= 1e-6",
    "islanded": "the trip splits the network (no power flow is tried)",
    "no_power_flow": "the power flow did not converge (PowerFlowDivergence)",
    "init_failed": "the devices could not be initialized at the power-flow point",
    "eig_failed": "the shift-invert eigenvalue search failed (singular pencil, ARPACK)",
    "error": "an unexpected exception (retried by a rerun)",
}
#: Added to each base-case eigenvalue to make the shift (1/s).
SHIFT_OFFSET = 1e-3
#: Real part at or above which a found eigenvalue counts as unstable (1/s).
UNSTABLE_RE = 1e-6


@dataclass(frozen=True)
class Outage:
    """One branch trip: the buses at its ends (either order) and its circuit ordinal."""

    from_bus: int
    to_bus: int
    circuit: str = "1"

    @property
    def key(self) -> str:
        """``"<from>-<to>(<circuit>)"``, the row's ``outage``."""
        return f"{self.from_bus}-{self.to_bus}({self.circuit})"


@dataclass(frozen=True)
class CaseSource:
    """A picklable recipe for the base case: a bundled case (``name``) or a PSS/E RAW + DYR.

    Attributes
    ----------
    name : str, optional
        Built-in case name or case folder (:func:`cases.catalog.load_case`).
    raw, dyr : str, optional
        PSS/E files (:func:`cases.psse.convert.convert_psse`); ``dyr`` optional with ``raw``.
    overlay : str, optional
        TOML overlay (SVCs, PMUs) applied to the converted case (:func:`cases.psse.overlay.apply_overlay`).
    on_unsupported : str
        ``convert_psse``'s choice for unsupported DYR records.
    """

    name: str | None = None
    raw: str | None = None
    dyr: str | None = None
    overlay: str | None = None
    on_unsupported: str = "skip"

    def build(self) -> Case:
        """The base :class:`~cases.model.Case`."""
        if (self.name is None) == (self.raw is None):
            raise BadInputError(f"CaseSource: give either name or raw, not {'both' if self.name else 'neither'}")
        if self.name is not None:
            from cases.catalog import load_case
            return load_case(self.name)
        from cases.psse.convert import convert_psse
        from cases.psse.dyr import read_dyr
        from cases.psse.overlay import apply_overlay, read_overlay
        from cases.psse.raw import read_raw
        case = convert_psse(read_raw(self.raw), read_dyr(self.dyr) if self.dyr else None,
                            on_unsupported=self.on_unsupported).case
        if self.overlay:
            case, _ = apply_overlay(case, read_overlay(self.overlay), str(self.overlay))
        return case


@dataclass(frozen=True)
class ModeTarget:
    """A base-case critical mode: its open- and closed-loop eigenvalues (1/s)."""

    label: str
    open_loop: complex
    closed_loop: complex


@dataclass(frozen=True)
class ScreenSpec:
    """Everything a task needs besides its outage (small: shipped with every task).

    Attributes
    ----------
    source : CaseSource
    sdcs : tuple of LeadLagSDC
        The closed-loop controllers (each names its signal and the SVC it drives).
    targets : tuple of ModeTarget
    delay_s, pade_order : float, int
        Delay of each measured signal in the closed loop and its Pade order.
    k : int
        Eigenvalues per shift.
    system_kwargs : tuple of (str, object)
        Keyword arguments of :func:`modelgen.build.build_system` (e.g. ``(("on_limit_violation", "widen"),)``).
    """

    source: CaseSource
    sdcs: tuple[LeadLagSDC, ...]
    targets: tuple[ModeTarget, ...]
    delay_s: float = 0.1
    pade_order: int = 2
    k: int = 6
    system_kwargs: tuple = ()

    def __post_init__(self):
        if not self.targets:
            raise BadInputError("ScreenSpec: no target modes")
        if int(self.k) != self.k or self.k < 1:
            raise BadInputError(f"ScreenSpec: k = {self.k!r}, must be an integer >= 1")


# --- per worker process: the base case and the base modes' eigenvectors, built once -----------------------
_CASES: dict[CaseSource, Case] = {}
_REFERENCES: dict[str, dict] = {}


def _base_case(source: CaseSource) -> Case:
    if source not in _CASES:
        _CASES[source] = source.build()
    return _CASES[source]


def resolve_outages(case: Case, outages) -> list[int]:
    """Branch-table rows of ``outages`` on ``case``; every missing branch named in one error.

    Parameters
    ----------
    case : Case
    outages : sequence of Outage

    Returns
    -------
    list of int

    Raises
    ------
    BadInputError
        An outage naming no in-service branch between its buses, or a circuit beyond the
        number of parallel ones, or the same branch twice.
    """
    br = case.branches
    on = np.flatnonzero(br["status"] == 1)
    between: dict[frozenset, list[int]] = {}
    for r in on:
        between.setdefault(frozenset((int(br["from_bus"][r]), int(br["to_bus"][r]))), []).append(int(r))
    rows, bad, seen = [], [], {}
    for o in outages:
        par = between.get(frozenset((int(o.from_bus), int(o.to_bus))), [])
        c = str(o.circuit).strip()
        if not par:
            bad.append(f"{o.key}: no in-service branch between buses {o.from_bus} and {o.to_bus}")
            continue
        if not c.isdigit() or not 1 <= int(c) <= len(par):
            bad.append(f"{o.key}: circuit {o.circuit!r}, the buses have {len(par)} parallel branch(es) "
                       f"(circuits 1..{len(par)})")
            continue
        r = par[int(c) - 1]
        if r in seen:
            bad.append(f"{o.key}: the same branch as {seen[r]}")
            continue
        seen[r] = o.key
        rows.append(r)
    if bad:
        raise BadInputError(f"N-1 screen on {case.name} ({br.source}): {len(bad)} outage(s) refused: "
                            + "; ".join(bad[:10]) + (f"; and {len(bad) - 10} more" if len(bad) > 10 else ""))
    return rows


def psse_line_outages(raw, case: Case, *, min_kv: float, max_kv: float = float("inf")) -> list[Outage]:
    """Every in-service RAW line (not transformer) with both ends in ``[min_kv, max_kv]`` kV.

    :func:`psse_line_records` without the RAW records.
    """
    return [o for o, _ in psse_line_records(raw, case, min_kv=min_kv, max_kv=max_kv)]


def psse_line_records(raw, case: Case, *, min_kv: float, max_kv: float = float("inf")) -> list[tuple]:
    """``(Outage, RAW Branch record)`` of every in-service RAW line with both ends in ``[min_kv, max_kv]`` kV.

    The RAW's circuit identifier becomes the ordinal of the line among the case's rows joining
    its buses (:func:`cases.psse.convert.convert_psse` writes the in-service lines in RAW order,
    before the transformers); each resolved row's r and x are checked against the RAW's R and X.

    Parameters
    ----------
    raw : RawData
        :func:`cases.psse.raw.read_raw`.
    case : Case
        The case converted from ``raw``.
    min_kv, max_kv : float
        Base voltage range of both ends (kV).

    Returns
    -------
    list of (Outage, Branch)

    Raises
    ------
    BadInputError
        A resolved row whose impedance is not the RAW line's (``case`` is not ``raw``'s conversion).
    """
    kv = {b.I: float(b.BASKV) for b in raw.buses}
    pos = case.bus_index()
    count: dict[frozenset, int] = {}
    chosen = []
    for br in raw.branches:
        i, j = int(br.I), abs(int(br.J))
        if br.ST != 1 or i not in pos or j not in pos:
            continue
        pair = frozenset((i, j))
        count[pair] = count.get(pair, 0) + 1
        if min_kv <= kv[i] <= max_kv and min_kv <= kv[j] <= max_kv:
            chosen.append((Outage(i, j, str(count[pair])), br))
    rows = resolve_outages(case, [o for o, _ in chosen])
    for (_, br), r in zip(chosen, rows):
        got = (float(case.branches["r"][r]), float(case.branches["x"][r]))
        if not np.allclose(got, (br.R, br.X), rtol=1e-9, atol=1e-12) and not (br.R == 0 and br.X == 0):
            raise BadInputError(f"RAW line {br.I}-{br.J} circuit {br.CKT!r} (line {br.line}): case row {r} "
                                f"({case.branches.source}) has r, x = {got}, the RAW {br.R}, {br.X}")
    return chosen


def _islanded_buses(case: Case, row: int) -> np.ndarray:
    """Bus numbers cut off from the slack bus when branch ``row`` trips (empty if none)."""
    br = case.branches
    pos = case.bus_index()
    keep = (br["status"] == 1) & (np.arange(br.rows) != row)
    i = np.array([pos[int(b)] for b in br["from_bus"][keep]], dtype=int)
    j = np.array([pos[int(b)] for b in br["to_bus"][keep]], dtype=int)
    nb = case.buses.rows
    g = sp.coo_matrix((np.ones(i.size), (i, j)), shape=(nb, nb))
    _, label = connected_components(g, directed=False)
    slack = pos[case.slack_bus]
    return np.asarray(case.buses["number"])[label != label[slack]]


def _mode_dict(lam: complex, mac: float | None) -> dict:
    return {"re": float(lam.real), "im": float(lam.imag), "damping": float(damping_ratio(np.array([lam]))[0]),
            "freq_hz": float(abs(lam.imag) / (2 * np.pi)), "mac": None if mac is None else float(mac)}


def _near(jz, mass, sigma: complex, k: int):
    lam, vec = eigs_near(sp.csc_matrix(jz), np.asarray(mass, float), sigma, k=k)
    return lam, vec


def _loops_and_modes(spec: ScreenSpec, case: Case) -> dict:
    """Open- and closed-loop eigenvalues (and vectors) near each target for ``case``."""
    op = operating_point(case, system_kwargs=dict(spec.system_kwargs))
    s = op.system
    jz, ju = s.jacobian(op.z0, op.u0)
    signals = [signal_from_name(op.case, d.signal, s) for d in spec.sdcs]
    h = output_rows(op, signals) if signals else []
    jc, mc, _ = closed_loop_pencil(op, jz, ju, list(zip(spec.sdcs, h)), delay_s=spec.delay_s,
                                   pade_order=spec.pade_order)
    n_grid = int(np.count_nonzero(s.mass))
    out = {"open": [], "closed": []}
    for t in spec.targets:
        out["open"].append(_near(jz, s.mass, complex(t.open_loop) + SHIFT_OFFSET, spec.k))
        lam, vec = _near(jc, mc, complex(t.closed_loop) + SHIFT_OFFSET, spec.k)
        out["closed"].append((lam, vec[:n_grid]))
    return out


def _base_reference(spec: ScreenSpec) -> dict:
    """Per loop and target, the base case's eigenvector of the eigenvalue nearest the target."""
    key = repr(spec)
    if key not in _REFERENCES:
        found = _loops_and_modes(spec, _base_case(spec.source))
        ref = {}
        for loop in ("open", "closed"):
            ref[loop] = []
            for t, (lam, vec) in zip(spec.targets, found[loop]):
                want = complex(t.open_loop if loop == "open" else t.closed_loop)
                i = int(np.argmin(np.abs(lam - want)))
                ref[loop].append(vec[:, i])
        _REFERENCES[key] = ref
    return _REFERENCES[key]


def _mac(ref: np.ndarray, vec: np.ndarray) -> np.ndarray:
    return np.abs(ref.conj() @ vec) ** 2 / (np.vdot(ref, ref).real * np.sum(np.abs(vec) ** 2, axis=0))


class _Collect(logging.Handler):
    """Keeps the warnings logged during one task for its row (the worker's stderr is nobody's)."""

    def __init__(self):
        super().__init__(logging.WARNING)
        self.lines: list[str] = []

    def emit(self, record):
        self.lines.append(record.getMessage().splitlines()[0][:300])


def screen_outage(spec: ScreenSpec, outage: Outage | None) -> dict:
    """One row of the screen: ``outage`` (``None``: the intact base case) evaluated.

    Never raises: a failure is the row's ``status`` (:data:`ROW_STATUSES`) with ``detail``.

    Parameters
    ----------
    spec : ScreenSpec
    outage : Outage or None

    Returns
    -------
    dict
        The row (module docstring).
    """
    t0 = time.perf_counter()
    row: dict = {"outage": "base" if outage is None else outage.key,
                 "from_bus": None if outage is None else int(outage.from_bus),
                 "to_bus": None if outage is None else int(outage.to_bus),
                 "circuit": None if outage is None else str(outage.circuit),
                 "status": None, "detail": "", "modes": [], "cl_critical_min_damping": None,
                 "ol_min_damping": None, "cl_min_damping": None}
    handler = _Collect()
    root = logging.getLogger()
    root.addHandler(handler)
    try:
        case = _base_case(spec.source)
        if outage is not None:
            r = resolve_outages(case, [outage])[0]
            cut = _islanded_buses(case, r)
            if cut.size:
                row["status"] = "islanded"
                row["detail"] = (f"{cut.size} bus(es) cut off from the slack bus {case.slack_bus}: "
                                 + ", ".join(str(int(b)) for b in cut[:10]) + (" ..." if cut.size > 10 else ""))
                return row
            status = np.array(case.branches["status"])
            status[r] = 0
            case = case.replace(branches=case.branches.replace(status=status))
        ref = _base_reference(spec)
        found = _loops_and_modes(spec, case)
        crit, unstable = [], False
        mins = {}
        for loop in ("open", "closed"):
            lam_all = np.concatenate([lam for lam, _ in found[loop]])
            osc = lam_all[lam_all.imag > 1e-9]
            mins[loop] = float(np.min(damping_ratio(osc))) if osc.size else None
            if loop == "closed":
                unstable = bool(np.any(lam_all.real >= UNSTABLE_RE))
        for i, t in enumerate(spec.targets):
            entry = {"target": t.label}
            for loop in ("open", "closed"):
                lam, vec = found[loop][i]
                mac = _mac(ref[loop][i], vec)
                j = int(np.argmax(mac))
                entry[loop] = _mode_dict(complex(lam[j]), mac[j])
            crit.append(entry["closed"]["damping"])
            row["modes"].append(entry)
        row["cl_critical_min_damping"] = float(min(crit))
        row["ol_min_damping"], row["cl_min_damping"] = mins["open"], mins["closed"]
        row["status"] = "unstable" if unstable else "stable"
    except PowerFlowDivergence as exc:
        row["status"], row["detail"] = "no_power_flow", str(exc)
    except (InitializationError, SingularJacobianError) as exc:
        row["status"], row["detail"] = "init_failed", f"{type(exc).__name__}: {exc}"
    except BadInputError as exc:          # a device that cannot start at this point (DeviceInitError, ...)
        row["status"], row["detail"] = "init_failed", f"{type(exc).__name__}: {exc}"
    except (NumericalFailure, RuntimeError, spla.ArpackNoConvergence, spla.ArpackError) as exc:
        row["status"], row["detail"] = "eig_failed", f"{type(exc).__name__}: {exc}"
    except Exception as exc:              # recorded, so the screen goes on and the failure is visible
        row["status"], row["detail"] = "error", f"{type(exc).__name__}: {exc}"
    finally:
        root.removeHandler(handler)
        row["warnings"] = handler.lines[:5] + ([f"... {len(handler.lines) - 5} more"] if len(handler.lines) > 5
                                               else [])
        row["seconds"] = time.perf_counter() - t0
        row["worker_pid"] = os.getpid()
        row["worker_rss_mib"] = peak_rss_mib()
        row["blas_threads"] = os.environ.get("OPENBLAS_NUM_THREADS")
    return row


def peak_rss_mib() -> float:
    """Peak resident memory of this process since it started its program (MiB).

    ``VmHWM`` of ``/proc/self/status`` where there is one: ``getrusage``'s ``ru_maxrss`` of a
    worker process started by fork + exec from a large client carries the client's peak at the
    fork (Linux keeps it across exec), so it would report the client's memory, not the worker's.
    """
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def read_rows(path) -> list[dict]:
    """The rows of a screen file; a last line cut short (killed run) is dropped and cut from the file.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    list of dict

    Raises
    ------
    BadInputError
        A broken line that is not the last, or a line that is not a screen row.
    """
    path = Path(path)
    if not path.exists():
        return []
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        keep = data.rfind(b"\n") + 1
        log.warning("%s: last line cut short (%d bytes, a killed run?) dropped", path, len(data) - keep)
        with open(path, "r+b") as fh:
            fh.truncate(keep)
        data = data[:keep]
    rows = []
    for n, line in enumerate(data.decode("utf-8", errors="replace").splitlines(), 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError as exc:
            raise BadInputError(f"{path}, line {n}: not a JSON row ({exc.msg}); not a screen file, or edited") from None
        if not isinstance(row, dict) or "outage" not in row or "status" not in row:
            raise BadInputError(f"{path}, line {n}: not an N-1 screen row (needs 'outage' and 'status')")
        rows.append(row)
    return rows


@dataclass
class ScreenResult:
    """What :func:`run_screen` did: every row of the file (latest per outage) and this run's count."""

    path: Path
    rows: list[dict]
    computed: int
    skipped: int
    seconds: float
    client_rss_mib: float
    workers: dict = field(default_factory=dict)       # pid -> peak RSS (MiB) reported by its rows


def _run_task(spec: ScreenSpec, outage: Outage | None) -> dict:
    return screen_outage(spec, outage)


def run_screen(spec: ScreenSpec, outages, out_path, *, scheduler: str | None = None, n_workers: int = 2,
               progress=None) -> ScreenResult:
    """Screen ``outages`` (and the base case) through Dask, appending each row to ``out_path``.

    Parameters
    ----------
    spec : ScreenSpec
    outages : sequence of Outage
        Resolved on the base case first: a missing branch is refused before anything runs.
    out_path : str or Path
        JSONL file; outages already in it (status other than ``error``) are skipped.
    scheduler : str, optional
        Address of a running Dask scheduler; ``None``: a local cluster.
    n_workers : int
        Single-threaded worker processes of the local cluster.
    progress : callable, optional
        Called with one line per finished row.

    Returns
    -------
    ScreenResult
    """
    from dask.distributed import Client, LocalCluster, as_completed
    t0 = time.perf_counter()
    outages = list(outages)
    resolve_outages(_base_case(spec.source), outages)
    out_path = Path(out_path)
    previous = read_rows(out_path)
    done = {r["outage"] for r in previous if r["status"] != "error"}
    todo = ([None] if "base" not in done else []) + [o for o in outages if o.key not in done]
    skipped = len(outages) + 1 - len(todo)
    log.info("N-1 screen: %d outages + base, %d already in %s, %d to run", len(outages), skipped, out_path, len(todo))
    fresh: list[dict] = []
    if todo:
        for name in ("distributed", "distributed.scheduler", "distributed.nanny", "distributed.core",
                     "distributed.worker", "distributed.http.proxy"):
            logging.getLogger(name).setLevel(logging.WARNING)
        cluster = None
        if scheduler is None:
            import dask
            with dask.config.set({"distributed.nanny.pre-spawn-environ.OPENBLAS_NUM_THREADS": 1,
                                  "distributed.nanny.pre-spawn-environ.OMP_NUM_THREADS": 1,
                                  "distributed.nanny.pre-spawn-environ.MKL_NUM_THREADS": 1}):
                cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                                       dashboard_address=None, silence_logs=logging.WARNING)
            client = Client(cluster)
        else:
            client = Client(scheduler)
        try:
            futures = [client.submit(_run_task, spec, o, pure=False) for o in todo]
            out_path.parent.mkdir(parents=True, exist_ok=True)
            with open(out_path, "a", encoding="utf-8") as fh:
                for n, fut in enumerate(as_completed(futures), 1):
                    row = fut.result()
                    fh.write(json.dumps(row) + "\n")
                    fh.flush()
                    fresh.append(row)
                    if progress is not None:
                        d = row["cl_critical_min_damping"]
                        progress(f"N-1 {n}/{len(todo)}: {row['outage']} {row['status']}"
                                 + ("" if d is None else f", closed-loop critical damping {100 * d:.2f} %")
                                 + f" ({row['seconds']:.1f} s)")
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    latest = {r["outage"]: r for r in previous + fresh}
    workers: dict = {}
    for r in latest.values():
        pid = r.get("worker_pid")
        if pid is not None:
            workers[pid] = max(workers.get(pid, 0.0), float(r.get("worker_rss_mib") or 0.0))
    return ScreenResult(out_path, list(latest.values()), len(todo), skipped, time.perf_counter() - t0,
                        peak_rss_mib(), workers)


def spec_to_json(spec: ScreenSpec) -> str:
    """The spec as JSON (targets' complex numbers as [re, im]), for the study's record."""
    d = asdict(spec)
    d["targets"] = [{"label": t.label, "open_loop": [t.open_loop.real, t.open_loop.imag],
                     "closed_loop": [t.closed_loop.real, t.closed_loop.imag]} for t in spec.targets]
    return json.dumps(d, default=str)
