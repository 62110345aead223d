"""Session-wide test settings.

``SHARED_DATA`` is the source-data folder (``$FACTSDSE_DATA`` or ``../shared/data``), and
``needs_data`` the one marker a test uses when it reads it: its skip reason starts with
``DATA_SKIP`` so that the skip policy below recognises it.

Skip policy under ``CI=true``: a skipped test is a failure (a missing dependency must not
hide a test), except the documented data skip, and only when the source data folder is
really absent (the fresh-clone run of ``.ci/run``).

Shared fixtures (session scope: each is built once per run).  The name says what it is:

=====================  =================================================================
``smib_case``          :class:`cases.model.Case` ``smib`` (Kundur Example 12.3)
``kundur2_case``       :class:`cases.model.Case` ``kundur2`` (two-area, four machines)
``ieee50_case``        :class:`cases.model.Case` ``ieee50`` (145 buses, 50 machines)
``kundur2_pf``         :class:`analysis.steady.powerflow.PowerFlowResult` of ``kundur2_case``
``ieee50_pf``          power flow of ``ieee50_case`` as stored (not a sweep point)
``smib_op``            :class:`analysis.steady.operating_point.OperatingPoint` of ``smib``
``kundur2_op``         operating point of ``kundur2``
``ieee50_op1700``      operating point of ``ieee50`` at the sweep point 2x1700 MW (thesis base)
``ieee50_op1800``      operating point of ``ieee50`` at 2x1800 MW (thesis chapter 4)
``ieee50_sparse``      ``(op, sm)``: the stored ``ieee50`` operating point and the sparse
                       0.1-2 Hz analysis of its pencil
                       (:func:`analysis.studies.large_system.sparse_modes`, k 20, tol 1e-13)
=====================  =================================================================

A :class:`~cases.model.Case` is immutable.  The arrays of the shared power flows and
operating points (``v``, ``s_gen``, ``z0``, ``u0``) are made read-only, so a test that writes
into one fails at once instead of changing what the next test sees; such a test copies first.
"""
from __future__ import annotations

import os

import numpy as np
import pytest

from cases.convert import default_data_dir

SHARED_DATA = default_data_dir()
DATA_SKIP = "shared source data not present"


def needs_data(*parts: str):
    """``skipif`` marker for a test that reads ``SHARED_DATA / parts...``."""
    path = SHARED_DATA.joinpath(*parts)
    return pytest.mark.skipif(not path.exists(), reason=f"{DATA_SKIP}: {path}")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    if os.environ.get("CI", "").lower() != "true" or not report.skipped or hasattr(report, "wasxfail"):
        return
    reason = str(report.longrepr[2] if isinstance(report.longrepr, tuple) else report.longrepr)
    if DATA_SKIP in reason and not SHARED_DATA.is_dir():
        return
    report.outcome = "failed"
    report.longrepr = (f"CI=true: test skipped ({reason}); under CI a skip is a failure, except "
                       f"'{DATA_SKIP}' when {SHARED_DATA} is absent")


# ------------------------------------------------------------------ shared cases and operating points
def _read_only(*arrays) -> None:
    for a in arrays:
        if isinstance(a, np.ndarray):
            a.setflags(write=False)


def _frozen_pf(pf):
    _read_only(*(getattr(pf, name, None) for name in ("v", "s_bus", "s_gen")))
    return pf


def _frozen_op(op):
    _frozen_pf(op.power_flow)
    _read_only(op.z0, op.u0)
    return op


@pytest.fixture(scope="session")
def smib_case():
    from cases.catalog import load_case
    return load_case("smib")


@pytest.fixture(scope="session")
def kundur2_case():
    from cases.catalog import load_case
    return load_case("kundur2")


@pytest.fixture(scope="session")
def ieee50_case():
    from cases.catalog import load_case
    return load_case("ieee50")


@pytest.fixture(scope="session")
def kundur2_pf(kundur2_case):
    from analysis.steady.powerflow import solve_power_flow
    return _frozen_pf(solve_power_flow(kundur2_case))


@pytest.fixture(scope="session")
def ieee50_pf(ieee50_case):
    from analysis.steady.powerflow import solve_power_flow
    return _frozen_pf(solve_power_flow(ieee50_case))


@pytest.fixture(scope="session")
def smib_op(smib_case):
    from analysis.steady.operating_point import operating_point
    return _frozen_op(operating_point(smib_case))


@pytest.fixture(scope="session")
def kundur2_op(kundur2_case):
    from analysis.steady.operating_point import operating_point
    return _frozen_op(operating_point(kundur2_case))


@pytest.fixture(scope="session")
def ieee50_op1700(ieee50_case):
    from analysis.steady.operating_point import operating_point
    return _frozen_op(operating_point(ieee50_case, 1700))


@pytest.fixture(scope="session")
def ieee50_op1800(ieee50_case):
    from analysis.steady.operating_point import operating_point
    return _frozen_op(operating_point(ieee50_case, 1800))


@pytest.fixture(scope="session")
def ieee50_sparse(ieee50_case):
    from analysis.steady.operating_point import operating_point
    from analysis.studies.large_system import sparse_modes
    op = operating_point(ieee50_case)
    s = op.system
    jz, ju = s.jacobian(op.z0, op.u0)
    return op, sparse_modes(jz, s.mass, s.z_names, s.machine_ports(), ju=ju, k=20, tol=1e-13)
