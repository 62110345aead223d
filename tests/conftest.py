"""Session-wide test settings.

``SHARED_DATA`` is the source-data folder (``$FACTSDSE_DATA`` or ``../shared/data``), and
``needs_data`` the one marker a test uses when it reads it: its skip reason starts with
``DATA_SKIP`` so that the skip policy below recognises it.

Skip policy under ``CI=true``: a skipped test is a failure (a missing dependency must not
hide a test), except the documented data skip, and only when the source data folder is
really absent (the fresh-clone run of ``.ci/run``).
"""
from __future__ import annotations

import os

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
