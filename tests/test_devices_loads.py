"""The ZIP load (modelgen/devices/zip_load.py) against its closed form, in the power flow and in a system.

* the injected current is :math:`-\\overline{S(V)/V}` with
  :math:`S(V) = (P_L + jQ_L)k_P(V) + (I_P + jI_Q)V + (Y_P - jY_Q)V^2`, above and below PQBRAK
  (where :math:`k_P = (V/V_{brk})^2`), and its exact linearization equals a central difference;
* the power flow with ZIP rows: the demand drawn at the solution is S(V) of every load; a
  constant-admittance part gives the same voltages as the same admittance as a bus shunt;
* imported ieee14/kundur with ``loads="zip"``: the stored RAW solution (constant-power loads)
  and an equilibrium of the dynamic model.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import DATA_SKIP
from devicekit import Setup, evaluate, instance

from analysis.steady.operating_point import operating_point
from analysis.steady.powerflow import solve_power_flow
from cases.model import Table

ZIP = {"PL": 0.8, "QL": 0.3, "IP": 0.4, "IQ": 0.1, "YP": 0.2, "YQ": 0.05, "PQBRAK": 0.7}

#: model -> its operating point (collected by tests/test_devices.py::test_every_model_is_covered).
SETUPS = {"zip": Setup(ZIP, v=0.97 * np.exp(-0.2j))}

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "andes"


def _s(d, vm):
    k = 1.0 if vm >= d["PQBRAK"] else (vm / d["PQBRAK"]) ** 2
    return complex(d["PL"], d["QL"]) * k + complex(d["IP"], d["IQ"]) * vm + complex(d["YP"], -d["YQ"]) * vm ** 2


@pytest.mark.parametrize("v", [0.97 * np.exp(-0.2j), 1.05 * np.exp(0.4j), 0.5 * np.exp(-1.0j)])
def test_injection_is_the_zip_demand(v):
    model, p, pvec, x0, y0, _ = instance("zip", SETUPS["zip"])
    w = np.array([v.real, v.imag])
    _, _, _, I, _, Iw, _ = evaluate(model, pvec, x0, y0, w)
    assert complex(*I) == pytest.approx(-np.conj(_s(ZIP, abs(v)) / v), rel=1e-13)
    h = 1e-6
    for j in range(2):
        dw = np.zeros(2)
        dw[j] = h
        fd = (evaluate(model, pvec, x0, y0, w + dw)[3] - evaluate(model, pvec, x0, y0, w - dw)[3]) / (2 * h)
        np.testing.assert_allclose(Iw[:, j], fd, rtol=1e-7, atol=1e-9)


def _kundur(loads):
    from cases.psse.convert import from_psse
    from cases.psse.dyr import read_dyr
    from cases.psse.raw import read_raw
    return from_psse(read_raw(DATA / "kundur.raw"), read_dyr(DATA / "kundur_gencls.dyr"), loads=loads)


needs_data = pytest.mark.skipif(not (DATA / "kundur.raw").is_file(), reason=DATA_SKIP)


@needs_data
def test_power_flow_draws_the_zip_demand_and_matches_a_shunt():
    case = _kundur("zip")
    t = case.loads
    cols = {k: np.asarray(t[k]) for k in t}
    # the same demand at 1 pu split into P, I and Z parts (50/30/20 % of P; Q: 70/10 % and -0.05 P capacitive)
    parts = {"PL": 0.5 * cols["PL"], "QL": 0.7 * cols["QL"] + 0.05 * cols["PL"], "IP": 0.3 * cols["PL"],
             "IQ": 0.1 * cols["QL"], "YP": 0.2 * cols["PL"], "YQ": 0.05 * cols["PL"]}
    zipped = case.replace(loads=Table("loads", {**cols, **parts}, t.source, t.lines))
    pf = solve_power_flow(zipped)
    pos = case.bus_index()
    for i in range(t.rows):
        k = pos[int(t["bus"][i])]
        d = {key: float(zipped.loads[key][i]) if key in zipped.loads else 0.7 for key in ZIP}
        drawn = pf.s_gen[k] - pf.s_bus[k]          # demand at a load bus without generation
        assert drawn == pytest.approx(_s(d, abs(pf.v[k])), rel=1e-9)
    # the admittance part as a ZIP part or as the same bus shunt: the same power flow
    p_only = {**cols, "PL": 0.8 * cols["PL"]}
    a = solve_power_flow(case.replace(loads=Table("loads", {**p_only, "YP": parts["YP"], "YQ": parts["YQ"]},
                                                  t.source, t.lines)))
    g, b = np.array(case.buses["g_shunt"]), np.array(case.buses["b_shunt"])
    for i in range(t.rows):
        k = pos[int(t["bus"][i])]
        g[k] += parts["YP"][i]
        b[k] += parts["YQ"][i]
    shunted = case.replace(buses=case.buses.replace(g_shunt=g, b_shunt=b),
                           loads=Table("loads", p_only, t.source, t.lines))
    np.testing.assert_allclose(a.v, solve_power_flow(shunted).v, atol=1e-11)


@needs_data
def test_imported_case_with_zip_loads_reaches_an_equilibrium():
    case = _kundur("zip")
    assert case.loads.rows == 2 and float(np.sum(case.buses["p_load"])) == 0.0
    pf = solve_power_flow(case)
    st = solve_power_flow(_kundur("bus"))
    np.testing.assert_allclose(pf.v, st.v, atol=1e-10)          # constant-power parts only
    op = operating_point(case)
    assert max(op.f_norm, op.g_norm) < 1e-8
    assert len([lab for g in op.system.groups for lab in g.labels if lab.startswith("ZL")]) == 2
