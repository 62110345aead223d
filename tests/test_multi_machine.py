"""Several machines at one bus (the PSS/E machine ID): keys, labels, wiring and the power-flow share.

A device table's ``id`` column (text, default ``1``) tells machines at one bus apart; an exciter
serves the machine with its (bus, id); the machines share the bus's generation by their
``p_weight``/``q_weight``.  Checked on kundur2 with machine 2 split into two halves of unequal
dispatch (3:1), against the case with one machine: the same power flow, an equilibrium, and
the two machines' electrical powers in the ratio of their weights.
"""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from analysis.steady.operating_point import operating_point
from cases.catalog import load_case
from cases.errors import CaseDataError
from cases.store import read_case


def _split(tmp_path, exciter_id="2") -> Path:
    folder = tmp_path / "k2"
    shutil.copytree(Path(load_case("kundur2").source).parent, folder)
    mac = (folder / "machines.csv").read_text().splitlines()
    head, rows = mac[0].split(","), [r.split(",") for r in mac[1:]]
    out = ["bus,id,p_weight,q_weight," + ",".join(head[1:])]
    for r in rows:
        if r[0] == "2":
            half = r[1:2] + ["450.0"] + r[3:]
            out += [f"2,1,3.0,1.0,{','.join(half)}", f"2,2,1.0,1.0,{','.join(half)}"]
        else:
            out.append(f"{r[0]},1,1.0,1.0,{','.join(r[1:])}")
    (folder / "machines.csv").write_text("\n".join(out) + "\n")
    exc = (folder / "exciters.csv").read_text().splitlines()
    two = [r for r in exc[1:] if r.startswith("2,")][0]
    (folder / "exciters.csv").write_text("\n".join(exc + [two]) + "\n")
    ex = (folder / "exciters.csv").read_text().splitlines()
    (folder / "exciters.csv").write_text("\n".join([ex[0].replace("bus,", "bus,id,", 1)]
                                                   + [r.replace(",", ",1,", 1) for r in ex[1:-1]]
                                                   + [ex[-1].replace(",", f",{exciter_id},", 1)]) + "\n")
    for name in ("stabilizers.csv",):
        path = folder / name
        if path.exists():
            lines = path.read_text().splitlines()
            path.write_text("\n".join([lines[0]] + [r for r in lines[1:] if not r.startswith("2,")]) + "\n")
    return folder


def test_two_machines_at_one_bus_share_its_generation(tmp_path):
    op = operating_point(read_case(_split(tmp_path)))
    assert max(op.f_norm, op.g_norm) < 1e-8
    s = op.system
    labels = [lab for g in s.groups for lab in g.labels]
    assert {"G2", "G2_2", "AVR2", "AVR2_2"} <= set(labels)
    g = [g for g in s.groups if "G2_2" in g.labels][0]
    bind = dict(zip(g.labels, g.bindings))
    assert bind["G2_2"]["Efd"].startswith("AVR2_2.") and bind["G2"]["Efd"].startswith("AVR2.")
    assert op.value("G2.Pe") == pytest.approx(3 * op.value("G2_2.Pe"), rel=1e-9)
    whole = operating_point(load_case("kundur2"))
    np.testing.assert_allclose(op.power_flow.v, whole.power_flow.v, atol=1e-12)
    assert op.value("G2.Pe") * 450 + op.value("G2_2.Pe") * 450 == pytest.approx(whole.value("G2.Pe") * 900, rel=1e-9)


def test_an_exciter_for_a_missing_machine_id_is_named(tmp_path):
    with pytest.raises(CaseDataError, match=r"exciters\.csv line 6 \(bus 2, id 3\): no machine at bus 2 with id 3"):
        read_case(_split(tmp_path, exciter_id="3"))
