"""The N-1 screen (analysis.studies.n1_screen) on ieee50 with a lead-lag SDC on its SVC.

The expected closed-loop damping of an outage comes from the dense route: the case with that
branch out, ``closed_loop_linear`` (the grid's reduced A, the optim-side Pade delay and
closed_loop) and ``modal_analysis`` (all eigenvalues of the dense A), not the sparse pencil the
screen uses.
"""
from __future__ import annotations

import json
from collections import Counter

import numpy as np
import pytest
from conftest import SHARED_DATA, needs_data

from analysis.control.closed_loop import closed_loop_linear
from analysis.control.conventional_sdc import LeadLagSDC
from analysis.smallsignal.modal import modal_analysis
from analysis.steady.operating_point import operating_point
from analysis.studies.n1_screen import (
    CaseSource,
    ModeTarget,
    Outage,
    ScreenSpec,
    psse_line_records,
    read_rows,
    resolve_outages,
    run_screen,
    screen_outage,
)
from cases.catalog import load_case
from cases.errors import BadInputError

# a residue-angle lead-lag for the 0.63 Hz inter-area mode (6.5 %) of ieee50 from SVC44.Vsup to
# th110-th140, its gain lowered to one the loop keeps stable with the 100 ms delay (7.5 %)
SDC = LeadLagSDC("th110-th140", 1.0, 10.0, 0.4776, 0.1352, 1, svc="SVC44")
DELAY = 0.1


def _dense_closed(case):
    op = operating_point(case)
    return modal_analysis(closed_loop_linear(op, SDC.controller(), delay_s=DELAY, pade_order=2,
                                             remote_inputs=[SDC.signal]))


@pytest.fixture(scope="module")
def case():
    return load_case("ieee50")


@pytest.fixture(scope="module")
def spec(case):
    op = operating_point(case)
    from analysis.smallsignal.linearize import linearize
    open_modes = modal_analysis(linearize(op))
    closed = _dense_closed(case)
    targets = []
    for m in [m for m in open_modes.modes if m.kind == "inter-area"][:2]:
        c = min(closed.modes, key=lambda q: abs(q.eigenvalue - m.eigenvalue))
        targets.append(ModeTarget(f"{m.freq_hz:.3f} Hz", complex(m.eigenvalue), complex(c.eigenvalue)))
    return ScreenSpec(CaseSource(name="ieee50"), (SDC,), tuple(targets), delay_s=DELAY, k=6)


@pytest.fixture(scope="module")
def cheap_spec():
    """A spec whose targets are never reached by the tests that use it (refusals, islanding)."""
    return ScreenSpec(CaseSource(name="ieee50"), (SDC,), (ModeTarget("dummy", -0.2 + 4j, -0.3 + 4j),))


def _radial(case) -> Outage:
    """The branch of the lowest-numbered bus with a single branch (its trip islands that bus)."""
    br = case.branches
    deg = Counter([int(b) for b in br["from_bus"]] + [int(b) for b in br["to_bus"]])
    bus = min(b for b, n in deg.items() if n == 1)
    r = int(np.flatnonzero((br["from_bus"] == bus) | (br["to_bus"] == bus))[0])
    return Outage(int(br["from_bus"][r]), int(br["to_bus"][r]))


def test_missing_branch_refused_by_name(case):
    with pytest.raises(BadInputError, match=r"1-77\(1\): no in-service branch between buses 1 and 77"):
        resolve_outages(case, [Outage(1, 2), Outage(1, 77)])
    with pytest.raises(BadInputError, match=r"1-2\(3\): circuit '3', the buses have 2 parallel"):
        resolve_outages(case, [Outage(1, 2, "3")])
    with pytest.raises(BadInputError, match=r"2-1\(1\): the same branch as 1-2\(1\)"):
        resolve_outages(case, [Outage(1, 2), Outage(2, 1)])
    # either orientation, circuits by table order
    assert resolve_outages(case, [Outage(2, 1, "2")]) == [1]


def test_run_refuses_before_starting(cheap_spec, tmp_path):
    out = tmp_path / "n1.jsonl"
    with pytest.raises(BadInputError, match=r"1-77\(1\)"):
        run_screen(cheap_spec, [Outage(1, 2), Outage(1, 77)], out)
    assert not out.exists()


def test_islanding_trip_is_a_row_status(case, cheap_spec):
    o = _radial(case)
    row = screen_outage(cheap_spec, o)
    assert row["status"] == "islanded"
    lone = o.to_bus if Counter(list(case.branches["from_bus"]) + list(case.branches["to_bus"]))[o.to_bus] == 1 \
        else o.from_bus
    assert f": {lone}" in row["detail"] and "1 bus(es) cut off" in row["detail"]


@needs_data("psse", "IEEE_39_bus.RAW")
def test_psse_lines_resolve_to_their_rows():
    from cases.psse.raw import read_raw
    path = SHARED_DATA / "psse" / "IEEE_39_bus.RAW"
    raw = read_raw(path)
    case = CaseSource(raw=str(path)).build()
    pairs = psse_line_records(raw, case, min_kv=0.0)
    live = [br for br in raw.branches if br.ST == 1]
    assert [br.line for _, br in pairs] == [br.line for br in live] and len(pairs) > 30
    rows = resolve_outages(case, [o for o, _ in pairs])
    assert np.allclose(case.branches["x"][rows], [br.X for _, br in pairs], rtol=1e-12)
    assert np.allclose(case.branches["r"][rows], [br.R for _, br in pairs], rtol=1e-12)


@needs_data("psse", "ACTIVSg2000.RAW")
def test_psse_lines_by_voltage_with_parallel_circuits():
    from cases.psse.raw import read_raw
    path = SHARED_DATA / "psse" / "ACTIVSg2000.RAW"
    raw = read_raw(path)
    case = CaseSource(raw=str(path)).build()
    kv = {b.I: b.BASKV for b in raw.buses}
    hv = psse_line_records(raw, case, min_kv=500.0)
    assert len(hv) == sum(1 for br in raw.branches if br.ST == 1 and kv[br.I] == 500 and kv[abs(br.J)] == 500)
    assert all(kv[o.from_bus] == 500 and kv[o.to_bus] == 500 for o, _ in hv)
    par = [(o, br) for o, br in hv if {o.from_bus, o.to_bus} == {3048, 1079}]
    assert [(o.circuit, br.CKT.strip()) for o, br in par] == [("1", "1"), ("2", "2")]
    rows = resolve_outages(case, [o for o, _ in hv])
    assert np.allclose(case.branches["x"][rows], [br.X for _, br in hv], rtol=1e-12)


def test_broken_last_line_dropped_broken_middle_refused(tmp_path):
    p = tmp_path / "rows.jsonl"
    good = json.dumps({"outage": "1-2(1)", "status": "stable"})
    p.write_text(good + "\n" + good.replace("1-2", "3-4")[:17])
    assert [r["outage"] for r in read_rows(p)] == ["1-2(1)"]
    assert p.read_text() == good + "\n"                       # cut to the last complete line
    p.write_text(good + "\n{broken\n" + good + "\n")
    with pytest.raises(BadInputError, match=r"rows.jsonl, line 2: not a JSON row"):
        read_rows(p)
    p.write_text('{"a": 1}\n')
    with pytest.raises(BadInputError, match="line 1: not an N-1 screen row"):
        read_rows(p)


@pytest.mark.slow
def test_screen_through_dask(case, spec, tmp_path):
    out = tmp_path / "n1.jsonl"
    radial = _radial(case)
    outages = [Outage(1, 2, "1"), Outage(1, 3), Outage(2, 6), radial]
    lines_at_progress = []
    res = run_screen(spec, outages, out, n_workers=2,
                     progress=lambda msg: lines_at_progress.append(len(out.read_text().splitlines())))
    # each row is in the file when its progress line is reported: written as it finishes
    assert lines_at_progress == [1, 2, 3, 4, 5]
    assert res.computed == 5 and res.skipped == 0
    rows = {r["outage"]: r for r in read_rows(out)}
    assert set(rows) == {"base"} | {o.key for o in outages}
    assert rows[radial.key]["status"] == "islanded"
    assert all(rows[o.key]["status"] == "stable" for o in outages[:3])
    assert rows["base"]["status"] == "stable"
    assert len({r["worker_pid"] for r in rows.values()}) >= 1
    # the base row finds the targets themselves
    for t, m in zip(spec.targets, rows["base"]["modes"]):
        assert complex(m["closed"]["re"], m["closed"]["im"]) == pytest.approx(t.closed_loop, abs=1e-8)
        assert m["closed"]["mac"] == pytest.approx(1.0, abs=1e-9)

    # one row against the dense closed loop of the case with that branch out
    o = outages[2]
    r = resolve_outages(case, [o])[0]
    status = np.array(case.branches["status"])
    status[r] = 0
    dense = _dense_closed(case.replace(branches=case.branches.replace(status=status)))
    for t, m in zip(spec.targets, rows[o.key]["modes"]):
        ref = min(dense.modes, key=lambda q: abs(q.eigenvalue - t.closed_loop))
        assert m["closed"]["damping"] == pytest.approx(ref.damping, abs=1e-6)
        assert m["closed"]["freq_hz"] == pytest.approx(ref.freq_hz, abs=1e-6)
        print(f"N-1 {o.key}, {t.label}: screen {m['closed']['damping']:.9f} @ {m['closed']['freq_hz']:.9f} Hz, "
              f"dense {ref.damping:.9f} @ {ref.freq_hz:.9f} Hz; base {t.closed_loop}")
    # the trip moved the mode (the comparison is not of the base case with itself)
    assert abs(rows[o.key]["modes"][0]["closed"]["damping"] - rows["base"]["modes"][0]["closed"]["damping"]) > 1e-5

    # a rerun computes nothing
    res2 = run_screen(spec, outages, out)
    assert res2.computed == 0 and res2.skipped == 5
    assert len(out.read_text().splitlines()) == 5

    # a killed run: the last row cut short is dropped and only that outage is redone
    text = out.read_text().splitlines(keepends=True)
    last = json.loads(text[-1])["outage"]
    out.write_text("".join(text[:-1]) + text[-1][:40])
    res3 = run_screen(spec, outages, out, n_workers=1)
    assert res3.computed == 1
    rows3 = read_rows(out)
    assert len(rows3) == 5 and rows3[-1]["outage"] == last
    assert {r["outage"] for r in rows3} == set(rows)


@pytest.mark.slow
def test_screen_on_a_running_scheduler(spec, tmp_path):
    """``scheduler=ADDRESS`` (the study's --scheduler): a cluster the caller started, left running."""
    from dask.distributed import LocalCluster
    out = tmp_path / "n1.jsonl"
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        res = run_screen(spec, [Outage(1, 3)], out, scheduler=cluster.scheduler_address)
        assert res.computed == 2
        assert cluster.scheduler_address and len(cluster.workers) == 1       # not closed by run_screen
    rows = read_rows(out)
    assert [r["status"] for r in rows] == ["stable", "stable"]
    assert {r["outage"] for r in rows} == {"base", "1-3(1)"}
