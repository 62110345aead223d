"""The compiled-code cache heals itself: damaged libraries, an unusable folder, stale build folders.

Every damaged cache must give the same numbers as the CasADi virtual machine (the
uncompiled functions of :func:`modelgen.codegen.assemble`, and scipy's
``SuperLU.solve`` for the LU kernel).  Loads of a truncated library run in a child
process: without the checksum check ``dlopen`` of such a file dies of SIGBUS, which
would take the test runner with it.
"""
import hashlib
import json
import logging
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

import modelgen.codegen as cg
from analysis.dynamics.events import Fault
from analysis.dynamics.simulate import simulate
from analysis.steady.operating_point import operating_point
from cases.catalog import load_case

pytestmark = pytest.mark.skipif(cg._compiler() is None, reason="no C compiler")

REPO = Path(__file__).resolve().parents[1]
SEED, N_V = 7, 3
TOL = 1e-12

# The child: build smib from the cache in $FACTSDSE_CACHE, print the compiled values as JSON.
CHILD = f"""
import json, logging, sys
import numpy as np, scipy.sparse as sp, scipy.sparse.linalg as spla
logging.basicConfig(level=logging.INFO, stream=sys.stderr, format="%(levelname)s %(name)s: %(message)s")
import modelgen.codegen as cg
from analysis.steady.operating_point import operating_point
from cases.catalog import load_case
op = operating_point(load_case("smib"))
s = op.system
sf = cg.assemble(s)
res = cg.compile_devices(s, sf)
V = np.random.default_rng({SEED}).standard_normal(({N_V}, sf.n_v))
out = {{"compiled": res is not None}}
if res is not None:
    out["cached"] = res.cached
    out["r"] = [np.asarray(res.rfun(v)).ravel().tolist() for v in V]
    out["j"] = [np.asarray(res.jfun(v)).ravel().tolist() for v in V]
jz, _ = s.jacobian(op.z0, op.u0)
A = (sp.diags(s.mass) - 0.5 / 120 * jz).tocsc()
lu = spla.splu(A, permc_spec="COLAMD", options={{"DiagPivotThresh": 0.1}})
k = cg.lu_kernel()
out["lu"] = k is not None
if k is not None:
    k.set(lu)
    b = np.random.default_rng({SEED}).standard_normal(s.n_z)
    x = k.solve(b)
    out["lu_err"] = float(np.max(np.abs(x - lu.solve(b))) / max(1.0, np.max(np.abs(x))))
print(json.dumps(out))
"""


def _ev(fun, v):
    return np.asarray(fun(v)).ravel()


@pytest.fixture(scope="module")
def smib():
    op = operating_point(load_case("smib"))
    return op, cg.assemble(op.system)


@pytest.fixture(scope="module")
def vm(smib):
    """Uncompiled (virtual machine) residual and Jacobian values at seeded points."""
    op, sf = smib
    V = np.random.default_rng(SEED).standard_normal((N_V, sf.n_v))
    return V, [_ev(sf.rfun, v) for v in V], [_ev(sf.jfun, v) for v in V]


@pytest.fixture(scope="module")
def lu_problem(smib):
    op, _ = smib
    s = op.system
    jz, _ = s.jacobian(op.z0, op.u0)
    A = (sp.diags(s.mass) - 0.5 / 120 * jz).tocsc()
    lu = spla.splu(A, permc_spec="COLAMD", options={"DiagPivotThresh": 0.1})
    return lu, np.random.default_rng(SEED).standard_normal(s.n_z)


@pytest.fixture(scope="module")
def pristine(smib, tmp_path_factory):
    """One build of the smib library and the LU kernel; tests damage copies of it."""
    op, sf = smib
    root = tmp_path_factory.mktemp("pristine")
    assert cg.compile_devices(op.system, sf, directory=root) is not None
    assert cg.lu_kernel(directory=root) is not None
    return root


@pytest.fixture
def cache(pristine, tmp_path, monkeypatch):
    """A fresh copy of the pristine cache as ``$FACTSDSE_CACHE`` (new files: never loaded here)."""
    root = tmp_path / "cache"
    shutil.copytree(pristine, root)
    monkeypatch.setenv("FACTSDSE_CACHE", str(root))
    monkeypatch.setattr(cg, "_warned_unusable", set())
    return root


def _library(root: Path, kind: str) -> Path:
    pattern = "factsdse_lu_*.so" if kind == "lu" else "factsdse_[0-9a-f]*.so"
    (lib,) = root.glob(pattern)
    return lib


def _truncate(lib: Path) -> None:
    with open(lib, "r+b") as fh:
        fh.truncate(lib.stat().st_size // 2)


def _random_bytes(lib: Path) -> None:
    lib.write_bytes(np.random.default_rng(SEED).bytes(lib.stat().st_size))


def _delete_checksum(lib: Path) -> None:
    lib.with_name(lib.name + ".json").unlink()


def _run_child(root: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", CHILD], cwd=REPO, capture_output=True, text=True,
                          timeout=120, env=dict(os.environ, FACTSDSE_CACHE=str(root)))


def _assert_child_equals_vm(proc, vm):
    assert proc.returncode == 0, f"child died (return code {proc.returncode}): {proc.stderr[-2000:]}"
    out = json.loads(proc.stdout)
    assert out["compiled"] and out["lu"], proc.stderr
    V, r_vm, j_vm = vm
    for r, j, rr, jj in zip(out["r"], out["j"], r_vm, j_vm):
        assert np.max(np.abs(np.array(r) - rr)) < TOL
        assert np.max(np.abs(np.array(j) - jj)) < TOL
    assert out["lu_err"] < TOL
    return out


def _check_devices(smib, vm):
    """Compile from ``$FACTSDSE_CACHE`` and compare with the virtual machine."""
    op, sf = smib
    res = cg.compile_devices(op.system, sf)
    assert res is not None
    V, r_vm, j_vm = vm
    for v, rr, jj in zip(V, r_vm, j_vm):
        assert np.max(np.abs(_ev(res.rfun, v) - rr)) < TOL
        assert np.max(np.abs(_ev(res.jfun, v) - jj)) < TOL
    return res


def _check_lu(lu_problem):
    lu, b = lu_problem
    k = cg.lu_kernel()
    assert k is not None
    k.set(lu)
    x = k.solve(b)
    assert np.max(np.abs(x - lu.solve(b))) < TOL * max(1.0, np.max(np.abs(x)))


def _warnings(caplog) -> list[str]:
    return [r.getMessage() for r in caplog.records
            if r.name == "modelgen.codegen" and r.levelno >= logging.WARNING]


# --------------------------------------------------------------------------- tests
def test_checksum_file_describes_the_library(cache, smib, caplog):
    for kind in ("devices", "lu"):
        lib = _library(cache, kind)
        rec = json.loads(lib.with_name(lib.name + ".json").read_text())
        assert rec["size"] == lib.stat().st_size
        assert rec["sha256"] == hashlib.sha256(lib.read_bytes()).hexdigest()
    with caplog.at_level(logging.INFO, logger="modelgen.codegen"):
        op, sf = smib
        assert cg.compile_devices(op.system, sf).cached
        assert cg.lu_kernel() is not None
    assert not _warnings(caplog)
    assert not list(cache.glob(cg._TMP_PREFIX + "*"))


def test_truncated_libraries_are_rebuilt_in_a_fresh_process(cache, vm):
    libs = [_library(cache, "devices"), _library(cache, "lu")]
    for lib in libs:
        _truncate(lib)
    proc = _run_child(cache)
    out = _assert_child_equals_vm(proc, vm)
    assert out["cached"] is False
    for lib in libs:
        assert f"cached library {lib} is damaged" in proc.stderr
        assert cg._check(lib) is None                          # rebuilt and verified
    again = _assert_child_equals_vm(_run_child(cache), vm)
    assert again["cached"] is True


@pytest.mark.parametrize("damage, reason", [(_random_bytes, "SHA-256 differs"),
                                            (_delete_checksum, "no checksum file")],
                         ids=["random-bytes", "no-checksum-file"])
@pytest.mark.parametrize("kind", ["devices", "lu"])
def test_damaged_library_is_deleted_and_rebuilt(cache, smib, vm, lu_problem, caplog, damage, reason, kind):
    lib = _library(cache, kind)
    damage(lib)
    with caplog.at_level(logging.WARNING, logger="modelgen.codegen"):
        if kind == "devices":
            assert _check_devices(smib, vm).cached is False
        else:
            _check_lu(lu_problem)
    (msg,) = _warnings(caplog)
    assert f"cached library {lib} is damaged ({reason}" in msg and "rebuilding" in msg
    assert cg._check(lib) is None


@pytest.mark.parametrize("kind", ["devices", "lu"])
def test_library_that_verifies_but_does_not_load_is_rebuilt_once(cache, smib, vm, lu_problem, caplog, kind):
    lib = _library(cache, kind)
    _random_bytes(lib)                                          # with a matching checksum file
    data = lib.read_bytes()
    lib.with_name(lib.name + ".json").write_text(
        json.dumps({"file": lib.name, "size": len(data), "sha256": hashlib.sha256(data).hexdigest()}))
    with caplog.at_level(logging.WARNING, logger="modelgen.codegen"):
        if kind == "devices":
            assert _check_devices(smib, vm).cached is False
        else:
            _check_lu(lu_problem)
    (msg,) = _warnings(caplog)
    assert f"library {lib} did not load" in msg and "invalid ELF header" in msg and "rebuilding" in msg


def test_library_that_never_loads_falls_back_to_the_vm(cache, smib, caplog, monkeypatch):
    op, sf = smib

    def refuse(*args, **kwargs):
        raise RuntimeError("cannot load shared library")

    monkeypatch.setattr(cg.ca, "external", refuse)
    monkeypatch.setattr(cg, "LUSolver", lambda path: refuse())
    with caplog.at_level(logging.WARNING, logger="modelgen.codegen"):
        assert cg.compile_devices(op.system, sf) is None
        assert cg.lu_kernel() is None
    msgs = _warnings(caplog)
    assert len(msgs) == 4
    assert "rebuilding it" in msgs[0] and "virtual machine" in msgs[1] and "unchanged" in msgs[1]
    assert "rebuilding it" in msgs[2] and "SuperLU" in msgs[3]


@pytest.mark.parametrize("where", ["below a file", "is a file"])
def test_unusable_cache_folder_falls_back_to_the_vm(smib, tmp_path, monkeypatch, caplog, where):
    op, _ = smib
    blocker = tmp_path / "blocker"
    blocker.write_text("a regular file: no folder can be made here, not even by root")
    folder = blocker / "cache" if where == "below a file" else blocker
    monkeypatch.setenv("FACTSDSE_CACHE", str(folder))
    monkeypatch.setattr(cg, "_warned_unusable", set())
    events = [Fault(2, 0.05, 0.1)]
    with caplog.at_level(logging.WARNING, logger="modelgen.codegen"):
        tr = simulate(op, events, t_end=0.3, compiled=True)
        assert cg.lu_kernel() is None
    (msg,) = _warnings(caplog)                                  # one warning, for both
    assert f"cache folder {folder} cannot be used" in msg and "results are unchanged but slower" in msg
    assert tr.meta["compiled"] is False
    ref = simulate(op, events, t_end=0.3, compiled=False)
    assert np.max(np.abs(tr.z - ref.z)) < TOL


def test_stale_build_folder_is_removed(cache, smib, vm, caplog):
    stale, live = cache / (cg._TMP_PREFIX + "killed"), cache / (cg._TMP_PREFIX + "running")
    for d in (stale, live):
        d.mkdir()
        (d / "factsdse_half.c").write_text("/* half */")
    old = time.time() - 2 * 3600
    os.utime(stale, (old, old))
    with caplog.at_level(logging.INFO, logger="modelgen.codegen"):
        assert _check_devices(smib, vm).cached
    assert not stale.exists() and live.exists()                # a running build is left alone
    assert f"removed the stale build folder {stale}" in caplog.text
    assert not _warnings(caplog)


def test_concurrent_builds_share_one_verified_library(tmp_path, vm):
    root = tmp_path / "cache"
    env = dict(os.environ, FACTSDSE_CACHE=str(root))
    procs = [subprocess.Popen([sys.executable, "-c", CHILD], cwd=REPO, env=env, text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE) for _ in range(2)]
    outs = []
    for p in procs:
        stdout, stderr = p.communicate(timeout=120)
        outs.append(_assert_child_equals_vm(subprocess.CompletedProcess(p.args, p.returncode, stdout, stderr),
                                            vm))
        assert "WARNING" not in stderr, stderr
    assert sorted(o["cached"] for o in outs) == [False, True]   # the loser used the winner's file
    for kind in ("devices", "lu"):
        assert cg._check(_library(root, kind)) is None
    assert not list(root.glob(cg._TMP_PREFIX + "*"))
