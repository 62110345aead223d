"""Generated C equals the CasADi virtual machine; cache, keys and the no-compiler fallback."""
import logging
from pathlib import Path

import numpy as np
import pytest

import modelgen.codegen as cg
from analysis.steady.operating_point import operating_point
from cases.catalog import load_case

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def op():
    """A private kundur2 operating point, not the shared ``kundur2_op``: these tests switch its
    system between the compiled and the virtual-machine functions (``System.set_compiled``),
    and a ``Simulator(compiled=True)`` elsewhere leaves a shared one compiled."""
    return operating_point(load_case("kundur2"))


def _eval(fun, v):
    return np.asarray(fun(v)).ravel()


def test_compiled_equals_uncompiled(op, tmp_path):
    s = op.system
    sf = cg.assemble(s)
    res = cg.compile_devices(s, sf, directory=tmp_path)
    if res is None:
        pytest.skip("no C compiler")
    rng = np.random.default_rng(1)
    for _ in range(3):
        v = rng.standard_normal(sf.n_v)
        assert np.max(np.abs(_eval(res.rfun, v) - _eval(sf.rfun, v))) < 1e-10
        assert np.max(np.abs(_eval(res.jfun, v) - _eval(sf.jfun, v))) < 1e-10
    # per-device externals through the system's own residual/Jacobian
    z = op.z0 + 1e-3 * rng.standard_normal(s.n_z)
    r_vm, (j_vm, _) = s.residual(z, op.u0), s.jacobian(z, op.u0)
    s.set_compiled(res.functions)
    try:
        assert np.max(np.abs(s.residual(z, op.u0) - r_vm)) < 1e-10
        assert abs(s.jacobian(z, op.u0)[0] - j_vm).max() < 1e-10
    finally:
        s.set_compiled(None)


def test_assembled_functions_equal_the_system(op):
    s = op.system
    sf = cg.assemble(s)
    rng = np.random.default_rng(2)
    z = op.z0 + 1e-2 * rng.standard_normal(s.n_z)
    v = np.zeros(sf.n_v)
    v[:s.n_z], v[s.n_z:s.n_z + s.n_u] = z, op.u0
    for gi, g in enumerate(s.groups):
        v[sf.p_slices[gi]] = g.param_matrix().ravel(order="F")
        v[sf.lim_slices[gi]] = g.flag_matrix().ravel(order="F")
    nd = cg.network_matrix(sf, s, s.ybus)
    import scipy.sparse as sp
    N = sp.csc_matrix((nd, sf.indices, sf.indptr), shape=(s.n_z, s.n_z))
    assert np.max(np.abs(_eval(sf.rfun, v) + N @ z - s.residual(z, op.u0))) < 1e-12
    J = sp.csc_matrix((_eval(sf.jfun, v) + nd, sf.indices, sf.indptr), shape=(s.n_z, s.n_z))
    assert abs(J - s.jacobian(z, op.u0)[0]).max() < 1e-12


def test_cache_reuse_and_key(op, tmp_path):
    s = op.system
    first = cg.compile_devices(s, None, directory=tmp_path)
    if first is None:
        pytest.skip("no C compiler")
    again = cg.compile_devices(s, None, directory=tmp_path)
    assert again.cached and again.library == first.library
    o1 = cg.compile_devices(s, None, directory=tmp_path, opt="-O1")
    assert o1.library != first.library                     # flags are part of the key
    assert not list(tmp_path.glob("*.c"))                  # generated C is not left behind


def test_default_cache_is_outside_the_repo(monkeypatch, tmp_path):
    monkeypatch.delenv("FACTSDSE_CACHE", raising=False)
    assert REPO not in cg.cache_dir().resolve().parents
    monkeypatch.setenv("FACTSDSE_CACHE", str(tmp_path / "c"))
    assert cg.cache_dir() == tmp_path / "c"


def test_no_compiler_warns_and_falls_back(op, monkeypatch, caplog):
    monkeypatch.setattr(cg, "_compiler", lambda: None)
    with caplog.at_level(logging.WARNING, logger="modelgen.codegen"):
        assert cg.compile_devices(op.system) is None
    assert "no C compiler" in caplog.text
    from analysis.dynamics.simulate import Simulator
    sim = Simulator(op, compiled=True)
    assert sim.compiled is False


def test_lu_kernel_equals_superlu(op):
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla
    k = cg.lu_kernel()
    if k is None:
        pytest.skip("no C compiler")
    s = op.system
    jz, _ = s.jacobian(op.z0, op.u0)
    A = (sp.diags(s.mass) - 0.5 / 120 * jz).tocsc()
    lu = spla.splu(A, permc_spec="COLAMD", options={"DiagPivotThresh": 0.1})
    k.set(lu)
    b = np.random.default_rng(3).standard_normal(s.n_z)
    x = k.solve(b)
    assert np.max(np.abs(x - lu.solve(b))) < 1e-12 * max(1.0, np.max(np.abs(x)))
    assert np.max(np.abs(A @ x - b)) < 1e-10
