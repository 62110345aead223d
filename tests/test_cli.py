"""The ``factsdse`` commands ``pf``, ``signals``, ``design``, ``codegen`` and ``demo`` run in-process
(``analysis.cli.main.main``), their output checked against references computed here:

* ``pf``: pandapower's ``runpp`` on the case converted to a MATPOWER ``ppc`` by hand here and
  loaded with pandapower's own ``from_ppc`` (its Y-bus, its Newton-Raphson);
* ``signals``: residues :math:`R_i = (c\\,v_i)(w_i^H b)/(w_i^H v_i)` from SciPy's left and right
  eigenvectors of the linearized model (not :mod:`analysis.smallsignal.modal`);
* ``design``: the controller file written by a real (residue-angle) design, closed with the
  plant again, has the printed critical damping (slow); bad arguments fail before any work;
* ``codegen estimator``: the C compiles with ``-std=c99 -Wall -Werror``, the header's names carry
  ``--name``, its sizes and channel names are those of the measurement model, and a C program
  written here against the header reproduces :class:`TrackingEstimator` on the same frames;
* ``demo``: the keys of ``summary.json`` documented in the README are the keys the demo code
  writes (static, fast) and the keys a real run writes (slow, ~7 min).
"""
from __future__ import annotations

import ast
import json
import re
import subprocess
import warnings
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

from analysis.cli.main import main

REPO = Path(__file__).resolve().parents[1]
KUNDUR_PMUS = (10, 20, 3, 13, 120, 110)


def _cli(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


# ------------------------------------------------------------------ pf
def _to_ppc(case) -> dict:
    """MATPOWER case (version 2) of a Case: MW/Mvar on ``base_mva``, bus types 3/2/1, from-side taps."""
    b, br, base = case.buses, case.branches, case.base_mva
    mp_type = {1: 3, 2: 2, 3: 1}
    bus = [[b["number"][i], mp_type[int(b["kind"][i])], b["p_load"][i] * base, b["q_load"][i] * base,
            b["g_shunt"][i] * base, b["b_shunt"][i] * base, 1, b["v_mag"][i], b["v_ang_deg"][i],
            float(b["base_kv"][i]) or 1.0, 1, 1.5, 0.5] for i in range(b.rows)]
    gen = [[b["number"][i], b["p_gen"][i] * base, 0.0, 9999.0, -9999.0, b["v_mag"][i], base, 1, 9999.0, -9999.0]
           for i in range(b.rows) if int(b["kind"][i]) in (1, 2)]
    branch = [[br["from_bus"][k], br["to_bus"][k], br["r"][k], br["x"][k], br["b"][k], 0, 0, 0,
               br["tap"][k], br["shift_deg"][k], br["status"][k], -360, 360] for k in range(br.rows)]
    return {"version": "2", "baseMVA": base, "bus": np.array(bus, float), "gen": np.array(gen, float),
            "branch": np.array(branch, float)}


@pytest.mark.parametrize("name, op", [("smib", None), ("kundur2", None), ("ieee50", 1700)])
def test_pf_equals_pandapower(capsys, name, op, request):
    """|V| and angle of every bus within 1e-8 pu / 1e-7 deg of pandapower (both solved to
    1e-9 MVA or tighter; seen: 1e-12 pu, 2e-10 deg)."""
    pp = pytest.importorskip("pandapower")
    from pandapower.converter.pypower import from_ppc

    from analysis.steady.operating_point import dispatch_sweep
    case = request.getfixturevalue(f"{name}_case")
    argv = ["pf", name, "--json"] + (["--op", op] if op else [])
    rc, out, _ = _cli(capsys, *argv)
    assert rc == 0
    res = json.loads(out)
    if op:
        case, _ = dispatch_sweep(case, op)
    with warnings.catch_warnings():                 # pandas FutureWarnings from inside pandapower
        warnings.simplefilter("ignore", FutureWarning)
        net = from_ppc(_to_ppc(case), f_hz=case.frequency_hz, validate_conversion=False)
        pp.runpp(net, tolerance_mva=1e-9, max_iteration=30, init="dc")
    buses = res["buses"]
    assert [r["bus"] for r in buses] == [int(n) for n in case.buses["number"]]
    vm = np.array([r["v"] for r in buses])
    va = np.array([r["angle_deg"] for r in buses])
    assert np.abs(vm - net.res_bus.vm_pu.values).max() < 1e-8
    assert np.abs(va - net.res_bus.va_degree.values).max() < 1e-7
    # generation at the slack: pandapower's ext_grid (MW) against ours (pu)
    slack = int(np.flatnonzero(np.asarray(case.buses["kind"]) == 1)[0])
    assert buses[slack]["p_gen"] * case.base_mva == pytest.approx(float(net.res_ext_grid.p_mw.iloc[0]), abs=1e-5)
    assert res["max_mismatch"] < 1e-8


# ------------------------------------------------------------------ signals
def test_signals_top_entries_are_the_largest_residues_from_the_eigenvectors(capsys, ieee50_op1700):
    from analysis.control.closed_loop import signal_from_name
    from analysis.smallsignal.linearize import linearize
    rc, out, _ = _cli(capsys, "signals", "ieee50", "--op", "1700", "--json")
    assert rc == 0
    res = json.loads(out)
    cands = res["candidates"]
    lam = complex(res["mode"]["real"], res["mode"]["imag"])
    top = [c["name"] for c in cands[:3]]
    lower = [cands[k]["name"] for k in (10, len(cands) // 2) if cands[k]["kind"] in ("current", "power")]
    names = top + lower
    op = ieee50_op1700
    lin = linearize(op, ["SVC44.Vsup"], [signal_from_name(op.case, n) for n in names])
    ev, wl, vr = sla.eig(lin.A, left=True, right=True)
    k = int(np.argmin(np.abs(ev - lam)))
    assert abs(ev[k] - lam) < 1e-8 * abs(lam)                  # the reported mode is an eigenvalue of A
    v, w = vr[:, k], wl[:, k]
    residues = (lin.C @ v) * (w.conj() @ lin.B[:, 0]) / (w.conj() @ v)
    for name, r in zip(names, residues):
        c = next(c for c in cands if c["name"] == name)
        assert complex(*c["residue"]) == pytest.approx(r, rel=1e-6), name
        assert c["residue_abs"] == pytest.approx(abs(r), rel=1e-6)
    mags = np.abs(residues)
    assert mags[0] >= mags[1] >= mags[2] >= mags[3:].max()      # the top of the ranking is the top


# ------------------------------------------------------------------ design
@pytest.fixture()
def no_design(monkeypatch):
    """Any design started is a failure: bad arguments must be refused before the work."""
    import analysis.control.design as design_mod

    def forbidden(*a, **k):
        raise AssertionError("the design started although the arguments were bad")
    monkeypatch.setattr(design_mod, "design_tiso", forbidden)
    monkeypatch.setattr(design_mod, "residue_tiso", forbidden)


@pytest.mark.parametrize("args, rc_expected, pattern", [
    (["--ops", "abc"], 2, r"--ops 'abc': give MW per swept machine as positive numbers"),
    (["--ops", "1600,-5"], 2, r"--ops '1600,-5'"),
    (["--ops", "1600,nan"], 2, r"--ops '1600,nan'"),
    (["--zeta", "2"], 2, r"--zeta"),
    (["--method", "hinf"], 2, r"invalid choice: 'hinf'"),
    (["--residue-fraction", "1.5"], 2, r"--residue-fraction"),
])
def test_design_rejects_bad_arguments_before_any_work(capsys, tmp_path, no_design, args, rc_expected, pattern):
    out = tmp_path / "ctrl.json"
    try:
        rc, _, err = _cli(capsys, "design", "ieee50", "--out", out, *args)
    except SystemExit as exc:                                   # argparse's own checks
        rc, err = exc.code, capsys.readouterr().err
    assert rc == rc_expected and re.search(pattern, err), err
    assert not out.exists()


def test_design_output_under_a_file_is_refused_before_any_work(capsys, tmp_path, no_design):
    f = tmp_path / "file"
    f.write_text("x")
    rc, _, err = _cli(capsys, "design", "ieee50", "--ops", "1700", "--out", f / "ctrl.json")
    assert rc == 2 and str(f) in err


@pytest.mark.slow
def test_design_residue_writes_a_controller_that_gives_the_printed_damping(capsys, tmp_path, ieee50_op1700):
    """A real design (residue-angle TISO at 2x1700 MW, ~20 s alone): the file, closed with the
    full linear model again, has a closed-loop eigenvalue with the printed critical damping and
    frequency, with both signals and with the remote signal lost."""
    from analysis.control.closed_loop import closed_loop_linear
    out = tmp_path / "ctrl.json"
    rc, text, _ = _cli(capsys, "design", "ieee50", "--method", "residue", "--ops", "1700", "--out", out)
    assert rc == 0 and out.is_file()
    rows = re.findall(r"^\s+1700\s+(ok|lost)\s+([-\d.]+)% @([\d.]+) Hz", text, flags=re.M)
    assert [r[0] for r in rows] == ["ok", "lost"]
    for state, damping, freq in rows:
        lin = closed_loop_linear(ieee50_op1700, out, remote_lost=state == "lost")
        lam = np.linalg.eigvals(lin.A)
        zeta = -lam.real / np.abs(lam)
        f = lam.imag / (2 * np.pi)
        hit = (np.abs(zeta * 100 - float(damping)) <= 0.006) & (np.abs(f - float(freq)) <= 0.0006)
        assert hit.any(), (state, damping, freq)


# ------------------------------------------------------------------ codegen
def _compiler():
    from analysis.estimation.codegen import find_compiler
    return find_compiler()


C_MAIN = r"""
#include <math.h>
#include <stdio.h>
#include "%(name)s.h"

static const double frames[%(n_frames)d][%(name)s_N_MEAS] = {%(frames)s};

int main(void) {
    %(name)s_config cfg;
    %(name)s_step_info info;
    %(name)s_default_config(&cfg);
    %(name)s_state *s = %(name)s_create(&cfg);
    if (!s) return 10;
    if (%(name)s_init(s, %(name)s_default_x0, %(name)s_default_p0)) return 11;
    for (int k = 0; k < %(n_frames)d; k++) {
        if (%(name)s_step(s, frames[k], &info)) return 12;
        const double *x = %(name)s_x(s);
        for (int i = 0; i < %(name)s_N_STATES; i++) printf("%%.17g%%c", x[i], i + 1 < %(name)s_N_STATES ? ',' : '\n');
    }
    printf("%%s\n", %(name)s_channel_names[%(name)s_N_MEAS - 1]);
    %(name)s_free(s);
    return 0;
}
"""


@pytest.mark.skipif(_compiler() is None, reason="no C compiler: the generated estimator cannot be compiled")
def test_codegen_estimator_compiles_and_matches_the_model_and_the_python_estimator(capsys, tmp_path, kundur2_case,
                                                                                   kundur2_pf):
    from analysis.estimation.estimator import TrackingEstimator
    from analysis.estimation.pmu import MeasurementModel, PmuSet, state_from_voltages, synthesize_measurements
    pmus = tmp_path / "pmus.txt"
    pmus.write_text("\n".join(map(str, KUNDUR_PMUS)) + "\n")
    name, out = "wams_est", tmp_path / "c"
    rc, text, _ = _cli(capsys, "codegen", "estimator", "kundur2", "--pmus", pmus, "--out", out, "--name", name,
                       "--json")
    assert rc == 0
    info = json.loads(text)
    model = MeasurementModel(kundur2_case, PmuSet(KUNDUR_PMUS))
    assert (info["n_states"], info["n_measurements"]) == (model.n_states, model.n_measurements) == (26, 48)
    h, c = Path(info["header"]).read_text(), Path(info["source"]).read_text()
    assert Path(info["header"]).name == f"{name}.h"
    # every name the header declares carries the prefix, and no other prefix is left anywhere
    declared = set(re.findall(r"\b(\w+)\s*\(", "\n".join(ln for ln in h.splitlines() if ln.rstrip().endswith(");"))))
    declared |= set(re.findall(r"#define (\w+)", h)) | set(re.findall(r"\b(\w+)\[\]", h))
    declared -= {"casadi_real", "casadi_int"}
    assert len(declared) > 20 and all(d.startswith(name + "_") for d in declared), sorted(declared)
    assert "factsdse_est" not in h + c
    assert re.search(rf"#define {name}_N_STATES {model.n_states}\b", h)
    assert re.search(rf"#define {name}_N_MEAS {model.n_measurements}\b", h)
    body = re.search(rf"{name}_channel_names\[\]\s*=\s*\{{(.*?)\}};", c, flags=re.S)
    assert body and re.findall(r'"([^"]*)"', body.group(1)) == list(model.channels)
    # a program of ours against the header: compiles, links, and tracks like the Python estimator
    x0 = state_from_voltages(kundur2_pf.v)
    rng_v = kundur2_pf.v[None, :] * (1 + 0.01 * np.sin(np.arange(12)[:, None] * 0.3 + np.arange(13)[None, :]))
    z, _ = synthesize_measurements(model, rng_v, 1e-3, seed=5)
    lit = ",".join("{" + ",".join(repr(float(x)) for x in row) + "}" for row in z)
    (out / "main.c").write_text(C_MAIN % {"name": name, "n_frames": len(z), "frames": lit})
    exe = out / "run"
    cc = _compiler()
    subprocess.run([cc, "-std=c99", "-Wall", "-Werror", "-O1", "-o", str(exe), str(out / "main.c"),
                    info["source"], "-lm"], check=True, capture_output=True, cwd=out, timeout=120)
    run = subprocess.run([str(exe)], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    lines = run.stdout.strip().splitlines()
    x_c = np.array([[float(v) for v in ln.split(",")] for ln in lines[:-1]])
    assert lines[-1] == model.channels[-1]
    est = TrackingEstimator(model, x0, alpha=0.8, beta=0.1, P0=1e-6, Q=1e-6, R=1e-6).run(z)
    assert np.abs(x_c - est.x_hat).max() < 1e-9


# ------------------------------------------------------------------ demo and summary.json
def _readme_summary_keys() -> set[str]:
    """The keys of the README's ``summary.json`` table (section ``factsdse demo --out DIR``)."""
    text = (REPO / "README.md").read_text()
    sec = text.split("## `factsdse demo --out DIR`", 1)[1].split("\n## ", 1)[0]
    table = sec.split("| key | content |", 1)[1].split("\n\n", 1)[0]
    rows = [ln.split("|")[1] for ln in table.splitlines() if ln.startswith("| `")]
    return {k for cell in rows for k in re.findall(r"`(\w+)`", cell)}


def _summary_keys_in_code() -> set[str]:
    """Top-level keys the demo code puts into ``summary``: ``summary["k"] = ...``,
    ``summary.setdefault("k", ...)`` and the dict literal ``summary = {...}`` of ``run_demo``."""
    keys = set()
    for path in (REPO / "analysis" / "studies" / "demo.py", REPO / "analysis" / "studies" / "stages.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Subscript) and isinstance(node.ctx, ast.Store) \
                    and isinstance(node.value, ast.Name) and node.value.id == "summary" \
                    and isinstance(node.slice, ast.Constant):
                keys.add(node.slice.value)
            elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) \
                    and node.func.attr == "setdefault" and isinstance(node.func.value, ast.Name) \
                    and node.func.value.id == "summary" and isinstance(node.args[0], ast.Constant):
                keys.add(node.args[0].value)
            elif isinstance(node, ast.AnnAssign | ast.Assign) and isinstance(node.value, ast.Dict):
                targets = [node.target] if isinstance(node, ast.AnnAssign) else node.targets
                if any(isinstance(t, ast.Name) and t.id == "summary" for t in targets):
                    keys |= {k.value for k in node.value.keys if isinstance(k, ast.Constant)}
    return keys


def test_summary_keys_written_by_the_demo_code_are_the_documented_ones():
    """Fails when the README documents a summary.json key that no stage writes, or a stage
    writes one that the README does not document."""
    documented, written = _readme_summary_keys(), _summary_keys_in_code()
    assert len(documented) >= 7
    assert not documented - written, f"documented in README.md but never written: {sorted(documented - written)}"
    assert not written - documented, f"written by the demo but not in README.md: {sorted(written - documented)}"


def test_demo_bad_case_fails_before_writing(capsys, tmp_path):
    out = tmp_path / "report"
    rc, _, err = _cli(capsys, "demo", "nope", "--out", out)
    assert rc == 2 and "nope" in err
    assert not out.exists()
    # a grid that is not the thesis's: refused before any work, with the commands that run the study on it
    rc, _, err = _cli(capsys, "demo", "kundur2", "--out", out)
    assert rc == 2 and "no machine at bus(es) 93, 110" in err and "factsdse design CASE --mode-hz" in err
    assert not out.exists()


@pytest.mark.slow
def test_demo_summary_json_has_exactly_the_documented_keys(capsys, tmp_path):
    """The whole demo (~7 min): summary.json's top-level keys are the README's, every stage
    succeeded, and index.md plus the two controller files exist."""
    out = tmp_path / "report"
    rc, _, _ = _cli(capsys, "demo", "--out", out)
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary) == _readme_summary_keys()
    assert "error" not in summary["tiso_design"]
    for name in ("index.md", "tiso_sdc.json", "conventional_sdc.json"):
        assert (out / name).is_file(), name
    assert {r["op_mw"] for r in summary["open_loop_modes"]} == {1400, 1500, 1600, 1700, 1800, 1900}
