"""Whole-system evaluation functions and compiled C for the device equations.

Two pieces:

:func:`assemble`
    builds two CasADi functions of one packed vector ``v = [z; u; p; lim]``
    (unknowns, exogenous inputs, every group's parameters and limiter flags):

    .. math::
        r(v) = R_{dev}(z, u),\\qquad j(v) = \\mathrm{nz}\\!\\left(\\partial R_{dev}/\\partial z\\right)

    where :math:`R_{dev}` is the device part of the DAE residual (device rows and
    the device current injections into the bus rows); the network part is the
    constant linear term :math:`N z` (``N`` from the bus admittance, see
    :func:`network_matrix`), so :math:`R = R_{dev} + N z` and
    :math:`\\partial R/\\partial z = \\partial R_{dev}/\\partial z + N`.  Each device
    type is one mapped call; the gather of its inputs and the scatter of its
    outputs are constant sparse matrix products inside the function, and the
    Jacobian nonzeros come out directly in the CSC order of one fixed pattern
    (device entries, network entries and the diagonal).  Called through
    CasADi's zero-copy ``Function.buffer`` these cost one C call per evaluation.

:func:`compile_devices`
    emits, in one pass, the C code of every device type's ``<name>_res`` and
    ``<name>_jac`` (one file, CasADi ``CodeGenerator``), compiles it with the
    system C compiler into a shared library cached outside the source tree
    (``$FACTSDSE_CACHE`` or ``~/.cache/factsdse/``) under a key made of
    ``system.equation_hash()`` and the compiler command, and loads the functions
    with ``casadi.external``.  :func:`install_compiled` puts them into the
    system (``system.set_compiled``).  Without a C compiler, or when the cache
    cannot be used (below), a warning is logged and ``None`` returned: the caller
    keeps the uncompiled (SX virtual machine) path.
    With ``sf`` the same file also carries the whole-system functions of
    :func:`assemble` (one C call per residual instead of one per device type).

:func:`lu_kernel`
    a small hand-written C kernel (compiled and cached the same way) doing the
    two sparse triangular sweeps with a SuperLU factorization, ``x = P_c U^{-1}
    L^{-1} P_r b``: for a few hundred unknowns scipy's ``SuperLU.solve`` costs
    several times more in call overhead than the arithmetic.  Returning ``None``
    (see below), the caller keeps ``SuperLU.solve``.

The cache folder heals itself:

- **Verified before loading.**  Each library ``<lib>.so`` has a checksum file
  ``<lib>.so.json`` (``size`` and ``sha256``), written after the library.  A
  library is opened (``dlopen``) only if its size and SHA-256 match: a truncated
  file would otherwise crash the process (SIGBUS).  On a mismatch or a missing
  checksum file one warning names the file, which is deleted and rebuilt.  A
  library that verifies but does not load is rebuilt once; failing again, a
  warning, and the uncompiled path.
- **Atomic writes.**  Each build runs in its own folder ``factsdse-tmp-*`` inside
  the cache folder; the library and then its checksum file are renamed
  (``os.replace``) into place complete.  Build folders older than an hour (left
  by a killed compile) are removed by the next call.
- **Concurrent processes.**  A build holds ``flock`` on ``<lib>.so.lock`` and
  checks again under it, so the loser of a race uses the winner's verified file;
  readers take no lock (a renamed file is always complete).
- **Unusable folder.**  If the cache folder cannot be created or written (a
  permission, a read-only disk, a path through a regular file), one warning per
  folder names it and the caller evaluates with the CasADi virtual machine (and
  solves with scipy): results are unchanged, only slower.  A verified library in
  a read-only folder is still used.
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import re
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

try:
    import fcntl
except ImportError:                 # not POSIX: builds rely on atomic renames alone
    fcntl = None

import casadi as ca
import numpy as np
import scipy.sparse as sp

from modelgen.system import System, device_functions

__all__ = ["SystemFunctions", "assemble", "network_matrix", "cache_dir", "compile_devices",
           "install_compiled", "CompileResult", "LUSolver", "lu_kernel", "function_name"]

log = logging.getLogger(__name__)


# ------------------------------------------------------------------------ assembly
@dataclass
class SystemFunctions:
    """Packed-vector functions of a system and the fixed CSC pattern of ``dR/dz``.

    ``v = [z; u; p; lim]``; ``p_slices``/``lim_slices`` give, per group index, the
    slice of ``v`` holding ``param_matrix()`` / ``flag_matrix()`` flattened column
    by column (instance after instance).
    """

    rfun: ca.Function
    jfun: ca.Function
    indptr: np.ndarray
    indices: np.ndarray
    diag_pos: np.ndarray          # CSC position of (i, i)
    net_pos: np.ndarray           # CSC positions of the network entries (4 per complex Y entry)
    net_rc: tuple                 # (row, col) of the complex Y entries (bus positions)
    n_v: int
    p_slices: dict = field(default_factory=dict)
    lim_slices: dict = field(default_factory=dict)
    compiled: bool = False


def _gather(vec: ca.MX, idx: np.ndarray, rows: int, n: int) -> ca.MX:
    if rows == 0:
        return ca.MX(0, n)
    return ca.reshape(vec[[int(i) for i in np.asarray(idx).ravel()]], rows, n)


def _selection(rows: np.ndarray, n_rows: int, n_cols: int) -> ca.DM:
    """Sparse 0/1 matrix S with S[rows[k], k] = 1 (duplicate rows add up)."""
    m = sp.csc_matrix((np.ones(len(rows)), (rows, np.arange(len(rows)))), shape=(n_rows, n_cols))
    m.sort_indices()
    return ca.DM(ca.Sparsity(n_rows, n_cols, m.indptr.tolist(), m.indices.tolist()), m.data.tolist())


def assemble(system: System, functions: dict | None = None) -> SystemFunctions:
    """Build :class:`SystemFunctions` for ``system`` (see the module docstring).

    ``functions[name] = (res, jac)`` replaces a device type's SX functions
    (e.g. the compiled ones of :func:`compile_devices`).
    """
    functions = functions or {}
    nz_, nu = system.n_z, system.n_u
    p_slices, lim_slices = {}, {}
    off = nz_ + nu
    for gi, g in enumerate(system.groups):
        k = len(g.model.parameters) * g.n
        p_slices[gi] = slice(off, off + k)
        off += k
    for gi, g in enumerate(system.groups):
        k = len(g.model.limited_states) * g.n
        lim_slices[gi] = slice(off, off + k)
        off += k
    n_v = off
    v = ca.MX.sym("v", n_v)
    z, zu = v[:nz_], v[:nz_ + nu]
    r_parts, r_rows, j_parts, j_rc = [], [], [], []
    for gi, g in enumerate(system.groups):
        fr, fj, (jr, jc) = device_functions(g.model)
        if g.model.name in functions:
            fr, fj = functions[g.model.name]
        own = system.own_index[gi]
        ns = len(g.model.states)
        n_own = own.shape[1]
        args = [_gather(z, own[:, :ns], ns, g.n), _gather(z, own[:, ns:], n_own - ns, g.n),
                _gather(zu, system.w_index[gi], system.w_index[gi].shape[1], g.n),
                ca.reshape(v[p_slices[gi]], len(g.model.parameters), g.n),
                ca.reshape(v[lim_slices[gi]], len(g.model.limited_states), g.n)]
        F, I = fr.map(g.n)(*args)
        nzv = fj.map(g.n)(*args)
        if g.model.injects:
            re, im = system.bus_rows(g.bus)
        else:
            re = im = np.full(g.n, -1)
        if n_own:
            r_parts.append(ca.vec(F))
            r_rows.append(own.ravel())
        if g.model.injects:
            r_parts.append(ca.vec(I))
            r_rows.append(np.column_stack([re, im]).ravel())
        out_rows = np.hstack([own, re[:, None], im[:, None]])
        in_cols = np.hstack([own, system.w_index[gi]])
        gr, gc = out_rows[:, jr].ravel(), in_cols[:, jc].ravel()
        if len(jr):
            j_parts.append(ca.vec(nzv))
            j_rc.append((gr, gc))
    # fixed CSC pattern: device entries (z columns), network entries, diagonal
    y = sp.coo_matrix(system.ybus)
    br, bc = y.row.astype(np.int64), y.col.astype(np.int64)
    nr = system.n_device + 2 * br
    ncol = system.n_device + 2 * bc
    net_r = np.concatenate([nr, nr, nr + 1, nr + 1])
    net_c = np.concatenate([ncol, ncol + 1, ncol, ncol + 1])
    dev_r = np.concatenate([rc[0] for rc in j_rc]) if j_rc else np.zeros(0, np.int64)
    dev_c = np.concatenate([rc[1] for rc in j_rc]) if j_rc else np.zeros(0, np.int64)
    diag = np.arange(nz_)
    all_r = np.concatenate([dev_r, net_r, diag])
    all_c = np.concatenate([dev_c, net_c, diag])
    keep = (all_r >= 0) & (all_c < nz_)
    key = all_c[keep] * nz_ + all_r[keep]
    ukey = np.unique(key)
    ucol, urow = np.divmod(ukey, nz_)
    indptr = np.searchsorted(ucol, np.arange(nz_ + 1)).astype(np.int32)
    indices = urow.astype(np.int32)

    def positions(r, c):
        return np.searchsorted(ukey, c * nz_ + r)

    dev_keep = (dev_r >= 0) & (dev_c < nz_)
    n_dev_vals = len(dev_r)
    # scatter matrix: CSC position <- local value (dropped entries get no row)
    sel_rows = np.full(n_dev_vals, -1)
    sel_rows[dev_keep] = positions(dev_r[dev_keep], dev_c[dev_keep])
    cols = np.flatnonzero(sel_rows >= 0)
    scat = sp.csc_matrix((np.ones(len(cols)), (sel_rows[cols], cols)), shape=(len(ukey), n_dev_vals))
    scat.sort_indices()
    S_j = ca.DM(ca.Sparsity(len(ukey), n_dev_vals, scat.indptr.tolist(), scat.indices.tolist()),
                scat.data.tolist())
    rows_all = np.concatenate(r_rows) if r_rows else np.zeros(0, np.int64)
    S_r = _selection(rows_all, nz_, len(rows_all))
    r_out = ca.mtimes(S_r, ca.vertcat(*r_parts)) if r_parts else ca.MX(nz_, 1)
    j_out = ca.mtimes(S_j, ca.vertcat(*j_parts)) if j_parts else ca.MX(len(ukey), 1)
    rfun = ca.Function(function_name(system.name, "res"), [v], [ca.densify(r_out)], ["v"], ["R_dev"])
    jfun = ca.Function(function_name(system.name, "jac_z"), [v], [ca.densify(j_out)], ["v"], ["nz"])
    return SystemFunctions(rfun, jfun, indptr, indices, positions(diag, diag),
                           positions(net_r, net_c), (br, bc), n_v, p_slices, lim_slices,
                           compiled=bool(functions))


def function_name(system_name: str, suffix: str) -> str:
    """A CasADi (and C) function name for ``system_name``'s ``suffix`` function: ``@`` becomes
    ``_at_``, every other run of characters outside ``[A-Za-z0-9]`` one underscore, a leading digit
    gets an ``s`` (``ieee50-thesis@1700`` -> ``ieee50_thesis_at_1700_res``; case names may
    carry ``-``, which CasADi refuses)."""
    stem = re.sub(r"[^A-Za-z0-9]+", "_", system_name.replace("@", "_at_")).strip("_") or "system"
    if not stem[0].isalpha():
        stem = "s" + stem
    return f"{stem}_{suffix}"


def network_matrix(sf: SystemFunctions, system: System, ybus: sp.spmatrix) -> np.ndarray:
    """CSC data (in ``sf``'s pattern) of the network term ``N`` of ``R = R_dev + N z``.

    Real form of :math:`-Y V` per bus: rows (re, im) of bus i, columns (re, im)
    of bus k get :math:`\\begin{bmatrix}-G & B\\\\ -B & -G\\end{bmatrix}`, ``Y = G + jB``.
    An entry of ``ybus`` outside the original pattern raises ``ValueError``.
    """
    ybus = sp.csc_matrix(ybus)
    br, bc = sf.net_rc
    vals = np.asarray(ybus[br, bc]).reshape(-1)
    outside = abs(ybus).sum() - np.abs(vals).sum()
    if outside > 1e-9 * max(1.0, abs(ybus).sum()):
        raise ValueError("network admittance has entries outside the original sparsity pattern "
                         "(a branch between buses that were not connected)")
    G, B = vals.real, vals.imag
    data = np.zeros(len(sf.indices))
    np.add.at(data, sf.net_pos, np.concatenate([-G, B, -B, -G]))
    return data


# ----------------------------------------------------------------------- compiling
_TMP_PREFIX = "factsdse-tmp-"     # build folders inside the cache folder
_STALE_S = 3600.0                 # a build folder untouched this long is left by a killed compile
_MISSING = "missing"
_FALLBACK_VM = "evaluating the equations with the CasADi virtual machine (not compiled)"
_FALLBACK_LU = "the triangular solves use scipy's SuperLU.solve (not compiled)"
_warned_unusable: set[str] = set()  # cache folders already reported unusable (one warning each)


def _cache_path() -> Path:
    return Path(os.environ.get("FACTSDSE_CACHE") or Path.home() / ".cache" / "factsdse")


def cache_dir() -> Path:
    """``$FACTSDSE_CACHE`` or ``~/.cache/factsdse`` (created; ``OSError`` if it cannot be)."""
    root = _cache_path()
    root.mkdir(parents=True, exist_ok=True)
    return root


def _warn_unusable(root: Path, exc: OSError, fallback: str) -> None:
    """One warning per process and folder: the cache cannot be used, what is done instead."""
    if str(root) in _warned_unusable:
        log.debug("cache folder %s still unusable (%s)", root, exc)
        return
    _warned_unusable.add(str(root))
    log.warning("cache folder %s cannot be used (%s): %s; results are unchanged but slower",
                root, exc.strerror or exc, fallback)


def _open_root(directory: Path | None, fallback: str) -> Path | None:
    """The cache folder (created), or ``None`` after :func:`_warn_unusable`."""
    root = Path(directory) if directory is not None else _cache_path()
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        _warn_unusable(root, exc, fallback)
        return None
    return root


def _sidecar(lib: Path) -> Path:
    return lib.with_name(lib.name + ".json")


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _check(lib: Path) -> str | None:
    """``None`` if ``lib`` matches its checksum file, :data:`_MISSING`, or what is wrong."""
    try:
        size = lib.stat().st_size
    except FileNotFoundError:
        return _MISSING
    except OSError as exc:
        return f"cannot be read: {exc.strerror or exc}"
    side = _sidecar(lib)
    try:
        rec = json.loads(side.read_text())
    except FileNotFoundError:
        return f"no checksum file {side.name}"
    except (OSError, ValueError) as exc:
        return f"checksum file {side.name} unreadable: {exc}"
    if not isinstance(rec, dict) or rec.get("size") != size:
        want = rec.get("size") if isinstance(rec, dict) else None
        return f"{size} bytes, the checksum file says {want}"
    try:
        if _sha256(lib) != rec.get("sha256"):
            return "SHA-256 differs from the checksum file"
    except OSError as exc:
        return f"cannot be read: {exc.strerror or exc}"
    return None


def _sweep_stale(root: Path) -> None:
    """Remove build folders older than :data:`_STALE_S` (left by killed compiles)."""
    now = time.time()
    for p in root.glob(_TMP_PREFIX + "*"):
        try:
            if p.is_dir() and now - p.stat().st_mtime > _STALE_S:
                shutil.rmtree(p)
                log.info("removed the stale build folder %s (left by a killed compile)", p)
        except OSError as exc:
            log.debug("could not remove the stale build folder %s: %s", p, exc)


@contextlib.contextmanager
def _build_lock(lib: Path):
    """Exclusive ``flock`` on ``<lib>.lock`` while building (``OSError`` if it cannot be created).

    Without ``flock`` (no ``fcntl``, or a file system refusing it) builds still never
    collide: each writes its own folder and renames complete files into place.
    """
    with open(lib.with_name(lib.name + ".lock"), "a") as fh:      # closing releases the lock
        if fcntl is not None:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX)
            except OSError as exc:
                log.debug("no lock on %s (%s): relying on atomic renames", fh.name, exc)
        yield


def _publish(out: Path, lib: Path, tmp: Path) -> None:
    """Rename ``out`` to ``lib``, then its checksum file (both written complete in ``tmp`` first)."""
    side = tmp / _sidecar(lib).name
    side.write_text(json.dumps({"file": lib.name, "size": out.stat().st_size, "sha256": _sha256(out)}) + "\n")
    os.replace(out, lib)
    os.replace(side, _sidecar(lib))


def _ensure(root: Path, lib: Path, build, rebuild: bool) -> bool | None:
    """Make ``lib`` verified: ``False`` if it already was, ``True`` if built, ``None`` if building failed.

    ``OSError`` when the folder cannot be written.  A damaged file is reported,
    deleted and rebuilt; the check is repeated under the lock, so the loser of a
    race uses the winner's file.
    """
    if not rebuild and _check(lib) is None:
        return False
    with _build_lock(lib):
        if not rebuild:
            problem = _check(lib)
            if problem is None:
                return False
            if problem != _MISSING:
                log.warning("cached library %s is damaged (%s): deleting and rebuilding it", lib, problem)
        lib.unlink(missing_ok=True)
        _sidecar(lib).unlink(missing_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=_TMP_PREFIX, dir=root))
        try:
            out = build(tmp)
            if out is None:
                return None
            _publish(out, lib, tmp)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    return True


def _load_error(exc: Exception, lib: Path) -> str:
    """The loader's reason in one line (CasADi's message lists every folder it searched)."""
    lines = [s.strip() for s in str(exc).splitlines() if s.strip()]
    for s in lines:
        if s.startswith(f"Error code: {lib}:"):
            return s[len("Error code: "):]
    return lines[0][:300] if lines else type(exc).__name__


def _obtain(root: Path, lib: Path, build, load, *, force: bool, fallback: str):
    """``(load(lib), cached, build_s)`` for a verified (or freshly built) ``lib``; ``None`` after a warning.

    A library that verifies but does not load is rebuilt once; failing again, ``None``.
    """
    _sweep_stale(root)
    rebuild = force
    for attempt in (1, 2):
        t0 = time.perf_counter()
        try:
            built = _ensure(root, lib, build, rebuild)
        except OSError as exc:
            _warn_unusable(root, exc, fallback)
            return None
        if built is None:
            return None
        try:
            return load(lib), not built, (time.perf_counter() - t0 if built else 0.0)
        except (OSError, RuntimeError, AttributeError) as exc:
            if attempt == 1:
                log.warning("library %s did not load (%s): rebuilding it", lib, _load_error(exc, lib))
                rebuild = True
            else:
                log.warning("the rebuilt library %s did not load either (%s): %s; results are unchanged "
                            "but slower", lib, _load_error(exc, lib), fallback)
    return None


@dataclass
class CompileResult:
    """Compiled device functions and what it took."""

    functions: dict
    library: Path
    compile_s: float              # 0 when the library came from the cache
    cached: bool
    command: list
    rfun: ca.Function | None = None      # compiled whole-system functions (when requested)
    jfun: ca.Function | None = None


def _compiler() -> str | None:
    for name in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if name and shutil.which(name):
            return name
    return None


def compile_devices(system: System, sf: SystemFunctions | None = None, *, opt: str = "-O2",
                    directory: Path | None = None, force: bool = False) -> CompileResult | None:
    """Generate, compile (or reuse) and load C for ``system`` (one file, one pass).

    The file holds every device type's ``<name>_res`` and ``<name>_jac`` and, when
    ``sf`` is given, the whole-system ``sf.rfun``/``sf.jfun`` (which call the device
    functions).  The library ``factsdse_<key>.so`` is keyed by
    ``system.equation_hash()``, the serialized system functions (the layout), the
    compiler and its flags, so changed equations, layout or flags never reuse
    stale code.  A cached library is loaded only after it matches its checksum
    file (see the module docstring); a damaged one is rebuilt.  Returns ``None``
    after a logged warning when no C compiler is available, compiling fails, the
    cache folder cannot be written or the library does not load: the caller then
    keeps the uncompiled (CasADi virtual machine) functions.
    """
    cc = _compiler()
    if cc is None:
        log.warning("no C compiler found (cc/gcc/clang, or $CC): using the uncompiled CasADi functions")
        return None
    flags = [opt, "-shared", "-fPIC"]
    h = hashlib.sha256(f"{system.equation_hash()}|{cc}|{' '.join(flags)}".encode())
    if sf is not None:
        h.update(sf.rfun.serialize().encode())
        h.update(sf.jfun.serialize().encode())
    key = h.hexdigest()[:16]
    root = _open_root(directory, _FALLBACK_VM)
    if root is None:
        return None
    lib = root / f"factsdse_{key}.so"
    models = sorted({g.model for g in system.groups}, key=lambda m: m.name)
    cmd: list = []

    def build(tmp: Path) -> Path | None:
        cg = ca.CodeGenerator(f"factsdse_{key}.c", {"with_header": False})
        for m in models:
            fr, fj, _ = device_functions(m)
            cg.add(fr)
            cg.add(fj)
        if sf is not None:
            cg.add(sf.rfun)
            cg.add(sf.jfun)
        src = Path(cg.generate(str(tmp) + os.sep))
        stamp = f"/* factsdse generated: equation hash {system.equation_hash()}, key {key} */\n"
        src.write_text(stamp + src.read_text())
        out = tmp / lib.name
        cmd[:] = [cc, *flags, str(src), "-o", str(out), "-lm"]
        try:
            subprocess.run(cmd, check=True, capture_output=True, text=True)
        except (OSError, subprocess.CalledProcessError) as exc:
            err = getattr(exc, "stderr", "") or str(exc)
            log.warning("compiling the generated C failed (%s): using the uncompiled path. %s",
                        " ".join(map(str, cmd)), err[:500])
            return None
        return out

    def load(path: Path):
        funcs = {m.name: (ca.external(f"{m.name}_res", str(path)), ca.external(f"{m.name}_jac", str(path)))
                 for m in models}
        if sf is None:
            return funcs, None, None
        return funcs, ca.external(sf.rfun.name(), str(path)), ca.external(sf.jfun.name(), str(path))

    got = _obtain(root, lib, build, load, force=force, fallback=_FALLBACK_VM)
    if got is None:
        return None
    (funcs, rfun, jfun), cached, elapsed = got
    return CompileResult(funcs, lib, elapsed, cached, cmd if not cached else [], rfun, jfun)


def install_compiled(system: System, **kwargs) -> CompileResult | None:
    """:func:`compile_devices` and ``system.set_compiled`` with the result (no-op if ``None``)."""
    res = compile_devices(system, None, **kwargs)
    if res is not None:
        system.set_compiled(res.functions)
    return res


# ------------------------------------------------------------ triangular solves
_LU_KERNEL = r"""
/* factsdse: solve A x = b with SuperLU's factors  Pr A Pc = L U  (L unit lower, U upper, CSC). */
void factsdse_lu_solve(int n, const int *Lp, const int *Li, const double *Lx,
                       const int *Up, const int *Ui, const double *Ux, const double *Ud,
                       const int *pr, const int *pc, const double *b, double *x, double *w) {
    int j, k;
    for (j = 0; j < n; ++j) w[pr[j]] = b[j];
    for (j = 0; j < n; ++j) {
        double wj = w[j];
        if (wj != 0.0)
            for (k = Lp[j]; k < Lp[j + 1]; ++k) if (Li[k] > j) w[Li[k]] -= Lx[k] * wj;
    }
    for (j = n - 1; j >= 0; --j) {
        double wj = w[j] / Ud[j];
        w[j] = wj;
        if (wj != 0.0)
            for (k = Up[j]; k < Up[j + 1]; ++k) if (Ui[k] < j) w[Ui[k]] -= Ux[k] * wj;
    }
    for (j = 0; j < n; ++j) x[j] = w[pc[j]];
}
"""


class LUSolver:
    """Triangular solves with a SuperLU factorization in compiled C (ctypes).

    ``scipy``'s ``SuperLU.solve`` spends most of its time in Python-level
    overhead for systems of a few hundred unknowns; this kernel does the two
    sparse triangular sweeps directly: with :math:`P_r A P_c = LU`,
    :math:`x = P_c\\,U^{-1}L^{-1}P_r b`.  :meth:`set` takes a new factorization.
    """

    def __init__(self, lib_path: Path):
        import ctypes
        self._ct = ctypes
        self._fn = ctypes.CDLL(str(lib_path)).factsdse_lu_solve
        self._fn.restype = None
        self._args = None

    def set(self, lu) -> None:
        ct = self._ct
        L, U = lu.L.tocsc(), lu.U.tocsc()
        n = L.shape[0]
        keep = [np.ascontiguousarray(a, dtype=np.int32) for a in (L.indptr, L.indices, U.indptr, U.indices,
                                                                   lu.perm_r, lu.perm_c)]
        vals = [np.ascontiguousarray(a, dtype=float) for a in (L.data, U.data, U.diagonal())]
        self._x, self._w = np.zeros(n), np.zeros(n)
        self._keep = (keep, vals)
        p = lambda a: ct.c_void_p(a.ctypes.data)          # noqa: E731
        self._n = ct.c_int(n)
        self._args = [p(keep[0]), p(keep[1]), p(vals[0]), p(keep[2]), p(keep[3]), p(vals[1]), p(vals[2]),
                      p(keep[4]), p(keep[5])]
        self._tail = [p(self._x), p(self._w)]

    def solve(self, b: np.ndarray) -> np.ndarray:
        """``A^{-1} b`` (a new array)."""
        b = np.ascontiguousarray(b, dtype=float)
        self._fn(self._n, *self._args, self._ct.c_void_p(b.ctypes.data), *self._tail)
        return self._x.copy()

    def bind(self, rhs: np.ndarray):
        """A no-argument function solving in place from the fixed buffer ``rhs``; it returns the
        solution buffer (overwritten by the next call).  Call again after :meth:`set`."""
        args = (self._n, *self._args, self._ct.c_void_p(rhs.ctypes.data), *self._tail)
        fn, x = self._fn, self._x

        def solve():
            fn(*args)
            return x
        return solve


def lu_kernel(directory: Path | None = None) -> LUSolver | None:
    """Compile (once, cached and verified like :func:`compile_devices`) and load the kernel.

    ``None`` without a compiler, or after a logged warning when compiling fails, the
    cache folder cannot be written or the library does not load; the caller then
    solves with scipy's ``SuperLU.solve`` (same results, slower).
    """
    cc = _compiler()
    if cc is None:
        return None
    key = hashlib.sha256(f"{_LU_KERNEL}|{cc}|-O2".encode()).hexdigest()[:16]
    root = _open_root(directory, _FALLBACK_LU)
    if root is None:
        return None
    lib = root / f"factsdse_lu_{key}.so"

    def build(tmp: Path) -> Path | None:
        src = tmp / "lu.c"
        src.write_text(_LU_KERNEL)
        out = tmp / lib.name
        try:
            subprocess.run([cc, "-O2", "-shared", "-fPIC", str(src), "-o", str(out)], check=True,
                           capture_output=True, text=True)
        except (OSError, subprocess.CalledProcessError) as exc:
            log.warning("compiling the LU solve kernel failed (%s): %s",
                        getattr(exc, "stderr", "") or exc, _FALLBACK_LU)
            return None
        return out

    got = _obtain(root, lib, build, LUSolver, force=False, fallback=_FALLBACK_LU)
    return None if got is None else got[0]
