"""The Dask batch runner: rows written as they finish, reruns skip finished tasks, failures recorded."""
from __future__ import annotations

import csv

import pytest

from analysis.cli.main import main as cli_main
from analysis.studies.batch import run_batch, task_key

pytest.importorskip("dask.distributed")

SCENARIO = """
name = "short-kundur2"
case = "kundur2"
t_end = 2.0

[[events]]
type = "fault"
bus = 3
t = 0.5
clear_after_s = 0.05
"""


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_batch_keeps_finished_rows_and_skips_them_on_rerun(tmp_path):
    sc = tmp_path / "short.toml"
    sc.write_text(SCENARIO)
    out = tmp_path / "batch.csv"
    first = [{"scenario": str(sc), "kind": "A", "seed": 0, "f_target": 0.6, "monitor": "G11"}]
    run_batch(first, out, n_workers=1)
    rows = _rows(out)
    assert len(rows) == 1 and rows[0]["kind"] == "A" and not rows[0]["error"]
    assert float(rows[0]["peak_deg"]) > 0
    # an "interrupted" batch: the finished task is not run again, the new ones are
    more = first + [{"scenario": str(sc), "kind": "A", "seed": 1, "f_target": 0.6, "monitor": "G11"},
                    {"scenario": str(tmp_path / "missing.toml"), "kind": "A", "seed": 0}]
    run_batch(more, out, n_workers=2)
    rows = _rows(out)
    assert len(rows) == 3
    assert rows[0]["task"] == task_key(first[0])                 # the first row is untouched
    errors = [r for r in rows if r["error"]]
    assert len(errors) == 1 and "missing.toml" in errors[0]["error"]


def test_batch_cli_rejects_bad_input_before_running(tmp_path, capsys):
    assert cli_main(["batch", "--scenarios", "fault-bus999", "--out", str(tmp_path / "x.csv")]) == 2
    assert "unknown scenario" in capsys.readouterr().err
    assert cli_main(["batch", "--cases", "BC", "--out", str(tmp_path / "x.csv")]) == 2
    assert "need --controller" in capsys.readouterr().err
    assert cli_main(["batch", "--cases", "B", "--controller", str(tmp_path / "no.json"),
                     "--out", str(tmp_path / "x.csv")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert not (tmp_path / "x.csv").exists()
