"""The two branch-current signals, each named for what it is, against modelgen.outputs.branch_current.

* ``I<p>-<q>`` of the design and the co-simulation (:func:`analysis.control.cosim.signal_function`)
  is the two-port current leaving bus p: it must equal :func:`modelgen.outputs.branch_current`
  (what the controller design linearizes) at an operating point;
* eq. 3.29 of the estimation study (:func:`analysis.estimation.estimator.series_current_magnitude`)
  is the current through the series impedance: it differs from the two-port current by exactly
  the charging term :math:`j\\tfrac{b}{2}V_p` (untapped branch), so the two agree on I63-66
  (no charging, no tap) and not on 6-7 (b = 1.47 pu).
"""
from __future__ import annotations

import numpy as np
import pytest

from analysis.control.cosim import signal_function
from analysis.estimation.estimator import series_current_magnitude
from analysis.estimation.pmu import MeasurementModel, PmuSet, state_from_voltages
from modelgen.outputs import branch_current, output_function


def _row(case, p, q):
    br = case.branches
    (i,) = [i for i in range(br.rows) if {int(br["from_bus"][i]), int(br["to_bus"][i])} == {p, q}]
    return {k: br[k][i] for k in ("r", "x", "b", "tap", "shift_deg")}


@pytest.mark.parametrize("p, q", [(63, 66), (6, 7), (7, 6)])
def test_two_port_and_series_currents_against_branch_current(ieee50_op1700, p, q):
    op = ieee50_op1700
    case = op.case
    f, _ = output_function(op.system, [branch_current(case, p, q)])
    two_port = float(np.asarray(f(op.z0)).ravel()[0])
    v = op.power_flow.v
    assert signal_function(case, f"I{p}-{q}")(v) == pytest.approx(two_port, rel=1e-12)

    model = MeasurementModel(case, PmuSet((p,)))
    series = float(series_current_magnitude(model, state_from_voltages(v), p, q))
    row = _row(case, p, q)
    assert row["tap"] in (0.0, 1.0) and row["shift_deg"] == 0.0
    pos = case.bus_index()
    vp, vq = v[pos[p]], v[pos[q]]
    i_series = (vp - vq) / complex(row["r"], row["x"])
    assert series == pytest.approx(abs(i_series), rel=1e-12)
    # the difference is exactly the charging current at the sending end
    assert abs(i_series + 0.5j * row["b"] * vp) == pytest.approx(two_port, rel=1e-12)
    if row["b"] == 0.0:
        assert series == pytest.approx(two_port, rel=1e-12)          # I63-66: the two coincide
    else:
        assert abs(series - two_port) > 1e-3 * two_port
