"""Tests of analysis.estimation.pmu: channels, h and H, observability, synthetic frames.

References used: central finite differences of h (for H); the pi/transformer two-port
written here from the branch table and Kirchhoff's current law against
``modelgen.network.build_ybus`` (for h); breadth-first neighbourhoods of the PMU buses
(for observability); first-order propagation of polar noise, checked by Monte Carlo
(eqs. 3.11-3.12); the periodogram slope (pink noise).
"""
from __future__ import annotations

import numpy as np
import pytest

from analysis.estimation.pmu import (
    BadDatum,
    MeasurementModel,
    PmuSet,
    UnobservableError,
    channel_sigmas,
    pink_noise,
    rectangular_current_sigma,
    state_from_voltages,
    synthesize_measurements,
    voltages_from_state,
    white_noise,
)
from cases.model import SCHEMAS, Case, Table
from modelgen.network import build_ybus

KUNDUR_PMUS = (10, 20, 3, 13, 120, 110)   # the neighbours of the six leaf buses


@pytest.fixture(scope="module")
def kundur(kundur2_case, kundur2_pf):
    """``(case, power-flow bus voltages)`` of kundur2, from the shared fixtures."""
    return kundur2_case, kundur2_pf.v


def _empty(kind):
    return Table(kind, {c.name: [] for c in SCHEMAS[kind] if c.default is None})


def small_case() -> Case:
    """Four buses, a double circuit 2-3 and a phase-shifting transformer 3-4."""
    buses = Table("buses", dict(number=[1, 2, 3, 4], kind=[1, 2, 3, 3], v_mag=[1.0] * 4,
                                v_ang_deg=[0.0] * 4, p_gen=[0, 1, 0, 0], q_gen=[0] * 4,
                                p_load=[0, 0, 1, 0.5], q_load=[0, 0, 0.3, 0.1], g_shunt=[0] * 4,
                                b_shunt=[0, 0, 0.1, 0]))
    br = Table("branches", dict(from_bus=[1, 2, 2, 3, 3, 1], to_bus=[2, 3, 3, 4, 1, 4],
                                r=[.01, .02, .02, 0, .01, .01], x=[.1, .2, .2, .1, .15, .1],
                                b=[.02, .04, .04, 0, .01, 0], tap=[1, 1, 1, 1.05, 1, 1],
                                shift_deg=[0, 0, 0, 5, 0, 0], status=[1, 1, 1, 1, 1, 0]))
    return Case("four", 100.0, 50.0, buses, br, *(_empty(k) for k in
                                                   ("machines", "exciters", "stabilizers", "svcs")))


def test_pmuset_rejects_unknown_duplicate_and_empty():
    case = small_case()
    with pytest.raises(ValueError, match=r"\[7\] are not buses of case 'four'"):
        MeasurementModel(case, PmuSet((2, 7)))
    with pytest.raises(ValueError, match=r"\[2\] listed more than once"):
        PmuSet((2, 3, 2))
    with pytest.raises(ValueError, match="no buses"):
        PmuSet(())
    with pytest.raises(ValueError, match="not an integer"):
        PmuSet((2.5,))


def test_channels_follow_eq_3_6_order_and_skip_out_of_service():
    # bus 2: from-end of both 2-3 circuits, to-end of 1-2; bus 4: to-end of 3-4 (1-4 is out).
    model = MeasurementModel(small_case(), PmuSet((2, 4)))
    names = ["theta@2", "theta@4", "V@2", "V@4"]
    cur = ["2-3#1", "2-3#2", "2-1", "4-3"]
    assert model.channels == tuple(names + [f"Ir@{c}" for c in cur] + [f"Ii@{c}" for c in cur])
    assert (model.n_states, model.n_measurements) == (8, 12)
    assert model.v_channels.tolist() == [False, False, True, True] + [False] * 8


def _independent_branch_current(case, v, from_bus, to_bus, at_from):
    """Two-port current from the raw branch table (MATPOWER convention, tap at from side)."""
    br = case.branches
    pos = case.bus_index()
    row = [i for i in range(br.rows) if br["from_bus"][i] == from_bus and br["to_bus"][i] == to_bus
           and br["status"][i] == 1][0]
    ys = 1.0 / complex(br["r"][row], br["x"][row])
    a = br["tap"][row] * np.exp(1j * np.deg2rad(br["shift_deg"][row]))
    ysh = 0.5j * br["b"][row]
    vf, vt = v[pos[from_bus]], v[pos[to_bus]]
    if at_from:
        return (ys + ysh) / abs(a) ** 2 * vf - ys / np.conj(a) * vt
    return -ys / a * vf + (ys + ysh) * vt


def test_h_matches_independent_two_port_on_small_case():
    case = small_case()
    model = MeasurementModel(case, PmuSet((3,)))
    rng = np.random.default_rng(3)
    v = (1 + 0.05 * rng.standard_normal(4)) * np.exp(1j * 0.2 * rng.standard_normal(4))
    h = model.h(state_from_voltages(v))
    expect = {"3-4": _independent_branch_current(case, v, 3, 4, True),
              "3-1": _independent_branch_current(case, v, 3, 1, True),
              "3-2#1": _independent_branch_current(case, v, 2, 3, False)}
    for label, current in expect.items():
        assert h[model.channel_index(f"Ir@{label}")] == pytest.approx(current.real, abs=1e-13)
        assert h[model.channel_index(f"Ii@{label}")] == pytest.approx(current.imag, abs=1e-13)
    assert h[model.channel_index("theta@3")] == pytest.approx(np.angle(v[2]), abs=1e-15)
    assert h[model.channel_index("V@3")] == pytest.approx(abs(v[2]), abs=1e-15)


def test_h_at_power_flow_satisfies_kcl_with_build_ybus(kundur):
    case, v = kundur
    buses = tuple(int(b) for b in case.buses["number"])          # a PMU everywhere
    model = MeasurementModel(case, PmuSet(buses))
    h = model.h(state_from_voltages(v))
    n_pmu = len(buses)
    cur = h[2 * n_pmu:2 * n_pmu + model.n_currents] + 1j * h[2 * n_pmu + model.n_currents:]
    pos, _ = model.current_pos
    leaving = np.bincount(pos, weights=cur.real, minlength=len(buses)) \
        + 1j * np.bincount(pos, weights=cur.imag, minlength=len(buses))
    shunt = case.buses["g_shunt"] + 1j * case.buses["b_shunt"]
    injection = build_ybus(case) @ v                              # I = Y V
    np.testing.assert_allclose(leaving + shunt * v, injection, rtol=0, atol=1e-12)
    # and against the raw-table two-port for every channel
    num = case.buses["number"]
    p, q = model.current_pos
    for i, row in enumerate(model.current_branch_rows):
        f_bus, t_bus = int(case.branches["from_bus"][row]), int(case.branches["to_bus"][row])
        at_from = int(num[p[i]]) == f_bus and int(num[q[i]]) == t_bus
        ref = _independent_branch_current(case, v, f_bus, t_bus, at_from)
        if np.sum((case.branches["from_bus"] == f_bus) & (case.branches["to_bus"] == t_bus)) == 1:
            assert abs(cur[i] - ref) < 1e-12


def test_jacobian_equals_central_differences(kundur):
    case, v = kundur
    model = MeasurementModel(case, PmuSet(KUNDUR_PMUS))
    rng = np.random.default_rng(11)
    for _ in range(3):
        x = state_from_voltages(v) + np.concatenate([0.1 * rng.standard_normal(13),
                                                     0.05 * rng.standard_normal(13)])
        H = model.H_dense(x)
        step = 1e-6
        fd = np.empty_like(H)
        for j in range(model.n_states):
            e = np.zeros(model.n_states)
            e[j] = step
            fd[:, j] = (model.h(x + e) - model.h(x - e)) / (2 * step)
        scale = np.abs(H).max()
        assert np.abs(H - fd).max() <= 1e-6 * scale
        # structure: theta/V rows are unit rows (eq. 3.20)
        k = len(KUNDUR_PMUS)
        pos = model.pmu_pos
        np.testing.assert_array_equal(H[:k], np.eye(26)[pos])
        np.testing.assert_array_equal(H[k:2 * k], np.eye(26)[13 + pos])


def _graph_unobservable(case, pmus):
    """Buses that are neither a PMU bus nor adjacent to one through an in-service branch."""
    br = case.branches
    seen = set(pmus)
    for f, t, s in zip(br["from_bus"], br["to_bus"], br["status"]):
        if s == 1 and (int(f) in pmus or int(t) in pmus):
            seen |= {int(f), int(t)}
    return sorted(set(int(b) for b in case.buses["number"]) - seen)


def test_observability_and_removal_of_pmus(kundur):
    case, v = kundur
    x = state_from_voltages(v)
    model = MeasurementModel(case, PmuSet(KUNDUR_PMUS))
    assert _graph_unobservable(case, KUNDUR_PMUS) == []
    assert model.check_observable(x) == 26
    pmus = list(KUNDUR_PMUS)
    while not _graph_unobservable(case, tuple(pmus)):
        pmus.pop()
    expected = _graph_unobservable(case, tuple(pmus))
    with pytest.raises(UnobservableError) as info:
        MeasurementModel(case, PmuSet(tuple(pmus))).check_observable(x)
    assert list(info.value.buses) == expected
    assert all(str(b) in str(info.value) for b in expected)
    assert info.value.rank < 26


def test_rectangular_sigma_closed_form_and_monte_carlo():
    s_r, s_i = rectangular_current_sigma(np.array([2.0 + 0j]), 0.01, 0.002)
    assert (s_r[0], s_i[0]) == pytest.approx((0.01, 0.002 * 2.0))              # theta_I = 0
    i0 = 1.3 * np.exp(1j * 0.7)
    s_r, s_i = rectangular_current_sigma(np.array([i0]), 0.01, 0.004)
    rng = np.random.default_rng(5)
    mag = abs(i0) + 0.01 * rng.standard_normal(400_000)
    ang = np.angle(i0) + 0.004 * rng.standard_normal(400_000)
    sample = mag * np.exp(1j * ang)
    assert np.std(sample.real) == pytest.approx(s_r[0], rel=0.01)
    assert np.std(sample.imag) == pytest.approx(s_i[0], rel=0.01)


def test_channel_sigmas_assemble_eqs_3_11_3_12(kundur):
    case, v = kundur
    model = MeasurementModel(case, PmuSet((13,)))
    x = state_from_voltages(v)
    sig = channel_sigmas(model, x, sigma_v=1e-3, sigma_theta=2e-3, sigma_i=5e-3, sigma_theta_i=1e-2)
    i = model.channel_index("Ir@13-14")
    current = _independent_branch_current(case, v, 13, 14, True)
    mag, ang = abs(current), np.angle(current)
    assert sig[model.channel_index("theta@13")] == 2e-3 and sig[model.channel_index("V@13")] == 1e-3
    assert sig[i] == pytest.approx(np.hypot(5e-3 * np.cos(ang), 1e-2 * mag * np.sin(ang)), rel=1e-12)
    assert sig[model.channel_index("Ii@13-14")] == pytest.approx(
        np.hypot(5e-3 * np.sin(ang), 1e-2 * mag * np.cos(ang)), rel=1e-12)


def _psd_slope(series):
    f = np.fft.rfftfreq(series.shape[1])[1:]
    psd = np.mean(np.abs(np.fft.rfft(series, axis=1)[:, 1:]) ** 2, axis=0)
    return np.polyfit(np.log(f), np.log(psd), 1)[0]


def test_pink_and_white_noise_spectra_and_sigma():
    rng = np.random.default_rng(2)
    pink = np.array([pink_noise(rng, 4096, 0.01) for _ in range(64)])
    white = np.array([white_noise(rng, 4096, 0.01) for _ in range(64)])
    np.testing.assert_allclose(pink.std(axis=1), 0.01, rtol=1e-12)
    assert _psd_slope(pink) == pytest.approx(-1.0, abs=0.1)
    assert _psd_slope(white) == pytest.approx(0.0, abs=0.1)
    assert white.std() == pytest.approx(0.01, rel=0.02)


def test_synthesis_seeding_bad_data_and_drops(kundur):
    case, v = kundur
    model = MeasurementModel(case, PmuSet(KUNDUR_PMUS))
    vt = np.tile(v, (50, 1))
    chan = model.channels[2 * len(KUNDUR_PMUS)]
    z, z_true = synthesize_measurements(model, vt, 1e-3, seed=7,
                                        bad_data=(BadDatum(chan, 20, 0.01),), dropped=(5,))
    z2, _ = synthesize_measurements(model, vt, 1e-3, seed=7)
    np.testing.assert_allclose(z_true[0], model.h(state_from_voltages(v)), atol=1e-15)
    assert np.all(np.isnan(z[5])) and not np.any(np.isnan(np.delete(z, 5, axis=0)))
    i = model.channel_index(chan)
    assert z[20, i] - z2[20, i] == pytest.approx(0.01, abs=1e-15)
    mask = np.ones_like(z, bool)
    mask[5] = False
    mask[20, i] = False
    np.testing.assert_array_equal(z[mask], z2[mask])
    # channel i draws from child i of the SeedSequence: independent of the channel count
    sub = MeasurementModel(case, PmuSet(KUNDUR_PMUS[:1]))
    zs, zs_true = synthesize_measurements(sub, vt, 1e-3, seed=7)
    np.testing.assert_array_equal((zs - zs_true)[:, 0], (z2 - z_true)[:, 0])
    with pytest.raises(ValueError, match="no channel 'Ir@999-1'"):
        synthesize_measurements(model, vt, 1e-3, seed=1, bad_data=(BadDatum("Ir@999-1", 1, 1.0),))
    with pytest.raises(ValueError, match=r"expected \(T, 13\)"):
        synthesize_measurements(model, v[None, :5], 1e-3, seed=1)


def test_state_voltage_round_trip():
    v = np.array([1.02 * np.exp(0.3j), 0.97 * np.exp(-1.1j)])
    np.testing.assert_allclose(voltages_from_state(state_from_voltages(v)), v, atol=1e-15)
