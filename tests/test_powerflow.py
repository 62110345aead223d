"""Tests of the Newton-Raphson power flow (``analysis.steady.powerflow``).

References used (none produced by the code under test):

* pandapower's ``runpp`` on its own ``pandapower.networks.case145()`` (IEEE 145-bus
  data shipped with pandapower, converted from MATPOWER independently of our reader);
* the solved voltages and branch flows MATPOWER stored in ``case11kundur.m``;
* a dense re-assembly of :math:`Y` from the branch formulas and the power balance
  :math:`S = V\\overline{YV}` evaluated with numpy;
* finite differences of the mismatch for the analytic Jacobian.
"""
from __future__ import annotations

import logging

import numpy as np
import pytest
from conftest import DATA_SKIP, SHARED_DATA

from analysis.steady.powerflow import (
    PowerFlowDivergence,
    dispatch,
    power_flow_jacobian,
    power_mismatch,
    solve_power_flow,
    specified_injection,
)
from cases.errors import CaseDataError, NumericalFailure
from cases.matpower import empty_table, read_matpower
from cases.mfile import parse_matrices
from cases.model import BUS_PQ, BUS_PV, BUS_SLACK, Case, Table
from modelgen.network import branch_admittances, build_ybus

DATA = SHARED_DATA / "matpower"


def _source(name):
    path = DATA / name
    if not path.exists():
        pytest.skip(f"{DATA_SKIP}: {path}")
    return path


@pytest.fixture(scope="module")
def case145():
    return read_matpower(_source("case145.m"))


@pytest.fixture(scope="module")
def kundur():
    return read_matpower(_source("case11kundur.m"))


def _dense_ybus(case: Case) -> np.ndarray:
    """Y assembled densely, branch by branch, from the pi + from-side ideal transformer model."""
    pos = case.bus_index()
    br, b = case.branches, case.buses
    y = np.diag(b["g_shunt"] + 1j * b["b_shunt"]).astype(complex)
    for k in range(br.rows):
        if br["status"][k] != 1:
            continue
        f, t = pos[int(br["from_bus"][k])], pos[int(br["to_bus"][k])]
        ys = 1 / complex(br["r"][k], br["x"][k])
        a = br["tap"][k] * np.exp(1j * np.deg2rad(br["shift_deg"][k]))
        half = 0.5j * br["b"][k]
        y[f, f] += (ys + half) / abs(a) ** 2
        y[f, t] += -ys / np.conj(a)
        y[t, f] += -ys / a
        y[t, t] += ys + half
    return y


def _check_power_balance(case: Case, res) -> None:
    """At the solution, S = V conj(Y V) (dense numpy) equals the specified injections."""
    y = _dense_ybus(case)
    s = res.v * np.conj(y @ res.v)
    spec = specified_injection(case)
    kind = case.buses["kind"]
    non_slack = kind != BUS_SLACK
    pq = kind == BUS_PQ
    np.testing.assert_allclose(s.real[non_slack], spec.real[non_slack], rtol=0, atol=1e-9)
    np.testing.assert_allclose(s.imag[pq], spec.imag[pq], rtol=0, atol=1e-9)
    # set points held
    fixed = kind != BUS_PQ
    np.testing.assert_allclose(np.abs(res.v[fixed]), case.buses["v_mag"][fixed], rtol=0, atol=1e-12)
    islack = np.flatnonzero(kind == BUS_SLACK)[0]
    assert np.angle(res.v[islack], deg=True) == pytest.approx(case.buses["v_ang_deg"][islack], abs=1e-12)
    # the result's own S and S_gen agree with the dense balance
    np.testing.assert_allclose(res.s_bus, s, rtol=0, atol=1e-9)
    load = case.buses["p_load"] + 1j * case.buses["q_load"]
    np.testing.assert_allclose(res.s_gen, s + load, rtol=0, atol=1e-9)


# --------------------------------------------------------------------------------------------
# case145 against pandapower

def _pandapower_case145_solution():
    """Solve pandapower's own case145 with runpp; return (vm, va_deg, iterations) per bus index.

    pandapower's ``case145()`` holds the 23 "tap 1.0" branches between buses of
    different nominal kV as transformers.  Fourteen of them carry line charging
    (MATPOWER BR_B > 0, capacitive), which the pandapower converter stored as a
    negative ``i0_percent``; pandapower >= 3.0 treats ``i0_percent`` as a magnitude
    and always builds an *inductive* magnetizing branch (pandapower issues #2557,
    #3110).  That reverses the sign of 14 charging susceptances (up to 0.1318 pu) and
    moves |V| by up to 0.013 pu.  To solve MATPOWER's problem we move that charging,
    with its capacitive sign, to bus shunts of b/2 at both ends (exact for ratio 1,
    no shift, pi model) and set those transformers' ``i0_percent`` to 0.
    """
    pp = pytest.importorskip("pandapower")
    pn = pytest.importorskip("pandapower.networks")
    logging.getLogger("pandapower").setLevel(logging.ERROR)
    net = pn.case145()
    trafo = net.trafo
    cap = trafo.index[trafo.i0_percent < 0]
    assert len(cap) == 14, "pandapower's case145 changed; re-check the charging fix-up"
    for k in cap:
        q_total_mvar = -trafo.at[k, "i0_percent"] / 100 * trafo.at[k, "sn_mva"]
        assert trafo.at[k, "pfe_kw"] == 0 and trafo.at[k, "shift_degree"] == 0
        for bus in (trafo.at[k, "hv_bus"], trafo.at[k, "lv_bus"]):
            # pandapower shunt: q_mvar > 0 absorbs (inductive), so capacitive is negative
            pp.create_shunt(net, bus, q_mvar=-q_total_mvar / 2, p_mw=0.0)
    net.trafo.loc[cap, "i0_percent"] = 0.0
    # no Q limits (runpp default enforce_q_lims=False), same slack, pi trafo model
    pp.runpp(net, algorithm="nr", init="flat", tolerance_mva=1e-9, max_iteration=30,
             calculate_voltage_angles=True, trafo_model="pi", enforce_q_lims=False, numba=False)
    assert net.converged
    return net, net.res_bus.vm_pu.to_numpy(), net.res_bus.va_degree.to_numpy(), \
        int(net._ppc["iterations"])


@pytest.mark.filterwarnings("ignore:tap_dependency_table is missing:DeprecationWarning")
def test_case145_matches_pandapower(case145):
    net, vm_pp, va_pp, _ = _pandapower_case145_solution()
    # pandapower bus index = MATPOWER bus number - 1; check the match with the bus data
    pos = case145.bus_index()
    p = np.array([pos[int(i) + 1] for i in net.bus.index])
    np.testing.assert_array_equal(net.bus.vn_kv.to_numpy(), case145.buses["base_kv"][p])
    load_mw = net.load.groupby("bus").p_mw.sum()
    for bus, p_mw in load_mw.items():
        assert case145.buses["p_load"][pos[int(bus) + 1]] * 100 == pytest.approx(p_mw)

    res = solve_power_flow(case145)
    d_vm = np.max(np.abs(res.v_mag[p] - vm_pp))
    d_va = np.max(np.abs(res.v_ang_deg[p] - va_pp))
    assert d_vm < 1e-6, f"max |V| difference to pandapower {d_vm:.3e} pu"
    assert d_va < 1e-4, f"max angle difference to pandapower {d_va:.3e} deg"


def test_case145_flat_start_same_solution(case145):
    stored = solve_power_flow(case145)
    flat = solve_power_flow(case145, flat_start=True)
    assert flat.iterations > stored.iterations
    np.testing.assert_allclose(flat.v, stored.v, rtol=0, atol=1e-9)


def test_case145_power_balance(case145):
    res = solve_power_flow(case145)
    assert res.max_mismatch < 1e-10
    _check_power_balance(case145, res)


SHIFTER = """function mpc = shifter
%SHIFTER  three buses, two off-nominal phase-shifting transformers
mpc.version = '2';
mpc.baseMVA = 100;
mpc.bus = [
	1	3	0	0	0	0	1	1.0	0	230	1	1.1	0.9;
	2	2	60	10	0	0	1	1.0	0	230	1	1.1	0.9;
	3	1	150	40	0	20	1	1.0	0	115	1	1.1	0.9;
];
mpc.gen = [
	1	0	0	300	-300	1.02	100	1	400	0;
	2	80	0	300	-300	1.01	100	1	300	0;
];
mpc.branch = [
	1	2	0.01	0.1	0.02	250	250	250	0	0	1	-360	360;
	2	3	0.002	0.05	0	250	250	250	0.98	3	1	-360	360;
	1	3	0.003	0.08	0	250	250	250	1.02	-5	1	-360	360;
];
"""


def test_phase_shifters_match_pandapower(tmp_path):
    """Tap and phase-shift convention: pandapower's from_ppc + runpp on the raw matrices.

    case145 has no phase shifter, so this small case checks the shift sign.
    """
    pp = pytest.importorskip("pandapower")
    from_ppc = pytest.importorskip("pandapower.converter.pypower").from_ppc
    logging.getLogger("pandapower").setLevel(logging.ERROR)
    path = tmp_path / "shifter.m"
    path.write_text(SHIFTER)
    m = parse_matrices(SHIFTER, "shifter.m")
    ppc = {"version": "2", "baseMVA": 100.0, "bus": m["mpc.bus"], "gen": m["mpc.gen"],
           "branch": m["mpc.branch"]}
    net = from_ppc(ppc, f_hz=60, validate_conversion=False)
    assert sorted(net.trafo.shift_degree) == [-5.0, 3.0]
    pp.runpp(net, init="flat", tolerance_mva=1e-10, calculate_voltage_angles=True,
             trafo_model="pi", numba=False)
    res = solve_power_flow(read_matpower(path))
    # from_ppc keeps MATPOWER bus numbers as the pandapower bus index
    order = net.bus.index.to_numpy()
    assert list(order) == [1, 2, 3]
    np.testing.assert_allclose(res.v_mag, net.res_bus.vm_pu.to_numpy(), rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.v_ang_deg, net.res_bus.va_degree.to_numpy(), rtol=0, atol=1e-7)


# --------------------------------------------------------------------------------------------
# Kundur two-area: MATPOWER's stored solution

def test_kundur_matches_matpower_stored_solution(kundur):
    """case11kundur.m stores MATPOWER's solved Vm, Va (9 digits) and branch flows (4 decimals, MW)."""
    res = solve_power_flow(kundur, flat_start=True)
    assert res.iterations <= 10
    _check_power_balance(kundur, res)
    text = _source("case11kundur.m").read_text()
    m = parse_matrices(text, "case11kundur.m")
    bus, branch = m["mpc.bus"], m["mpc.branch"]
    np.testing.assert_allclose(res.v_mag, bus[:, 7], rtol=0, atol=1e-8)
    np.testing.assert_allclose(res.v_ang_deg, bus[:, 8], rtol=0, atol=1e-6)
    # branch flows S_f = V_f conj(yff V_f + yft V_t), S_t likewise, in MW / MVAr
    ba = branch_admittances(kundur)
    v = res.v
    s_f = v[ba.f] * np.conj(ba.yff * v[ba.f] + ba.yft * v[ba.t]) * kundur.base_mva
    s_t = v[ba.t] * np.conj(ba.ytf * v[ba.f] + ba.ytt * v[ba.t]) * kundur.base_mva
    np.testing.assert_allclose(s_f.real, branch[ba.index, 13], rtol=0, atol=1e-3)
    np.testing.assert_allclose(s_f.imag, branch[ba.index, 14], rtol=0, atol=1e-3)
    np.testing.assert_allclose(s_t.real, branch[ba.index, 15], rtol=0, atol=1e-3)
    np.testing.assert_allclose(s_t.imag, branch[ba.index, 16], rtol=0, atol=1e-3)


# --------------------------------------------------------------------------------------------
# Jacobian

def test_jacobian_matches_finite_differences(case145):
    rng = np.random.default_rng(7)
    kind = case145.buses["kind"]
    pv, pq = np.flatnonzero(kind == BUS_PV), np.flatnonzero(kind == BUS_PQ)
    pvpq = np.concatenate([pv, pq])
    ybus = build_ybus(case145)
    s_spec = specified_injection(case145)
    nb = case145.buses.rows
    va = rng.uniform(-0.3, 0.3, nb)
    vm = rng.uniform(0.9, 1.1, nb)
    jac = power_flow_jacobian(ybus, vm * np.exp(1j * va), pvpq, pq).toarray()

    def f(x):
        a, m = va.copy(), vm.copy()
        a[pvpq] = x[:pvpq.size]
        m[pq] = x[pvpq.size:]
        return power_mismatch(ybus, m * np.exp(1j * a), s_spec, pvpq, pq)

    x0 = np.concatenate([va[pvpq], vm[pq]])
    h = 1e-6
    cols = rng.choice(x0.size, size=25, replace=False)
    for c in cols:
        e = np.zeros_like(x0)
        e[c] = h
        fd = (f(x0 + e) - f(x0 - e)) / (2 * h)
        np.testing.assert_allclose(jac[:, c], fd, rtol=1e-6, atol=1e-5 * max(1, np.abs(fd).max()))


# --------------------------------------------------------------------------------------------
# divergence

def _two_bus(p_load: float, q_load: float = 0.0) -> Case:
    buses = Table("buses", {"number": [1, 2], "kind": [BUS_SLACK, BUS_PQ], "v_mag": [1.0, 1.0],
                            "v_ang_deg": [0.0, 0.0], "p_gen": [0.0, 0.0], "q_gen": [0.0, 0.0],
                            "p_load": [0.0, p_load], "q_load": [0.0, q_load],
                            "g_shunt": [0.0, 0.0], "b_shunt": [0.0, 0.0]})
    branches = Table("branches", {"from_bus": [1], "to_bus": [2], "r": [0.01], "x": [0.1], "b": [0.0]})
    return Case(name="two_bus", base_mva=100.0, frequency_hz=60.0, buses=buses, branches=branches,
                machines=empty_table("machines"), exciters=empty_table("exciters"),
                stabilizers=empty_table("stabilizers"), svcs=empty_table("svcs"))


def test_two_bus_closed_form():
    """Receiving-end voltage of a lossy line with load P + jQ: solve the quartic for |V2|."""
    r, x, p, q = 0.01, 0.1, 2.0, 0.5
    res = solve_power_flow(_two_bus(p, q))
    # |V2|^4 + (2(rP + xQ) - |V1|^2)|V2|^2 + (r^2 + x^2)(P^2 + Q^2) = 0, high-voltage root
    bq = 2 * (r * p + x * q) - 1.0
    cq = (r ** 2 + x ** 2) * (p ** 2 + q ** 2)
    v2 = np.sqrt((-bq + np.sqrt(bq ** 2 - 4 * cq)) / 2)
    assert abs(res.v[1]) == pytest.approx(v2, abs=1e-12)


def test_two_bus_huge_load_diverges():
    # maximum transferable power over r = 0.01, x = 0.1 at unity power factor is ~4.5 pu
    with pytest.raises(PowerFlowDivergence,
                       match=r"two_bus'.*did not converge in 30 iteration\(s\).*worst mismatch "
                             r"[0-9.e+]+ pu in [PQ] at bus 2$"):
        solve_power_flow(_two_bus(50.0))


def test_case145_heavy_load_diverges(case145):
    b = case145.buses
    heavy = case145.replace(buses=b.replace(p_load=20 * b["p_load"], q_load=20 * b["q_load"]))
    with pytest.raises(PowerFlowDivergence,
                       match=r"did not converge in 12 iteration\(s\) \(tol 1e-10 pu\); worst mismatch "
                             r"[0-9.e+]+ pu in [PQ] at bus \d+$"):
        solve_power_flow(heavy, max_iter=12)


def test_disconnected_network_is_refused_before_the_power_flow():
    two = _two_bus(1.0)
    with pytest.raises(CaseDataError, match=r"<memory>: the only branch is out of service \(status 0\); "
                                            r"the 2 buses are not connected"):
        two.replace(branches=two.branches.replace(status=[0]))
    assert issubclass(PowerFlowDivergence, NumericalFailure)


def test_singular_jacobian_is_a_numerical_failure():
    # connected, but the line's admittance 1/(j 1e300) underflows: Jacobian singular or step not finite
    two = _two_bus(1.0)
    weak = two.replace(branches=two.branches.replace(r=[0.0], x=[1e300]))
    with pytest.raises(PowerFlowDivergence, match=r"power flow of case 'two_bus'"):
        solve_power_flow(weak)


def test_bad_arguments(case145):
    with pytest.raises(ValueError, match=r"v0 has shape \(3,\), expected \(145,\)"):
        solve_power_flow(case145, v0=np.ones(3))
    with pytest.raises(ValueError, match=r"tol = 0"):
        solve_power_flow(case145, tol=0)
    with pytest.raises(TypeError):
        solve_power_flow(case145, toll=1e-8)


def test_v0_start(case145):
    ref = solve_power_flow(case145)
    again = solve_power_flow(case145, v0=ref.v)
    assert again.iterations == 0
    np.testing.assert_allclose(again.v, ref.v, rtol=0, atol=1e-14)


# --------------------------------------------------------------------------------------------
# dispatch

def test_dispatch_moves_balance_to_slack(kundur):
    base = solve_power_flow(kundur)
    pos = kundur.bus_index()
    new = dispatch(kundur, {1: 6.5, 2: 7.5})
    assert new.buses["p_gen"][pos[1]] == 6.5 and kundur.buses["p_gen"][pos[1]] == 7.0
    res = solve_power_flow(new)
    assert res.s_gen.real[pos[1]] == pytest.approx(6.5, abs=1e-10)
    assert res.s_gen.real[pos[2]] == pytest.approx(7.5, abs=1e-10)
    slack = pos[kundur.slack_bus]
    # the slack covers the 0 net change plus the change in losses; losses = sum of P injections
    d_slack = res.s_gen.real[slack] - base.s_gen.real[slack]
    d_losses = res.s_bus.real.sum() - base.s_bus.real.sum()
    assert d_slack == pytest.approx(d_losses, abs=1e-9)
    _check_power_balance(new, res)


def test_dispatch_unknown_bus(kundur):
    with pytest.raises(CaseDataError, match=r"dispatch on case 'case11kundur': bus 99 is not a bus"):
        dispatch(kundur, {99: 1.0})
