"""Importing the package, or drawing its figures, leaves the user's matplotlib backend alone.

A notebook user who imports :mod:`analysis.studies.report` must keep the inline backend: no
module may call ``matplotlib.use`` (at import or in a plotting function) nor import pyplot.
Run in a subprocess with ``MPLBACKEND=svg`` (not the Agg a switch would set).
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

SCRIPT = r"""
import importlib, pkgutil, sys
import numpy as np
import matplotlib
before = matplotlib.get_backend()
import analysis
for m in pkgutil.walk_packages(analysis.__path__, "analysis."):
    importlib.import_module(m.name)
from analysis.studies.report import compass_plot, eigenvalue_plot, stacked_plot, time_plot
out = sys.argv[1]
t = np.linspace(0, 1, 11)
time_plot(out + "/t.png", t, {"a": t}, "y", "time")
stacked_plot(out + "/s.png", t, {"a": t, "b": -t}, "y", "stacked", limits=(-1, 1))
eigenvalue_plot(out + "/e.png", {"open": np.array([-0.1 + 2j, -1 + 5j])}, "eig")
compass_plot(out + "/c.png", {"G1": 1 + 0j, "G2": -0.5 + 0.1j}, "shape")
print(before, matplotlib.get_backend(), "matplotlib.pyplot" in sys.modules)
"""


def test_imports_and_report_figures_keep_the_backend(tmp_path):
    env = {**os.environ, "MPLBACKEND": "svg"}
    out = subprocess.run([sys.executable, "-c", SCRIPT, str(tmp_path)], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    before, after, pyplot = out.stdout.split()[-3:]
    assert before == "svg"
    assert after == "svg", f"the backend was switched to {after}"
    assert pyplot == "False", "a module imported matplotlib.pyplot"
    assert all((tmp_path / f"{n}.png").stat().st_size > 1000 for n in "tsec")
