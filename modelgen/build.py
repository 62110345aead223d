"""Build the :class:`~modelgen.system.System` of a :class:`~cases.model.Case`.

Device configuration rules
--------------------------
* machines: ``model = 1`` -> two-axis, ``0`` -> classical; ``all_classical=True``
  makes every machine classical (x'_d, H, D of the data; r_a neglected) and drops
  exciters, stabilizers and SVCs -- the usual screening model.
* an exciter (AC4A) at a two-axis machine drives its E_fd; without one E_fd is
  a constant exogenous input ``G<bus>.Efd``.
* a stabilizer (PSS1A) at a machine reads its speed and feeds V_s of its exciter;
  without one V_s is a constant (zero) input ``AVR<bus>.Vs``.
* every bus with nonzero load gets a constant-impedance load ``L<bus>``.
* a slack bus without a machine is an infinite bus ``INF<bus>``.
* SVC inputs ``SVC<bus>.Vref`` and ``SVC<bus>.Vsup`` are exogenous unless a
  controller binds ``Vsup`` (``vsup_source``).

Instance names: ``G<bus>``, ``AVR<bus>``, ``PSS<bus>``, ``SVC<bus>``, ``L<bus>``.
"""
from __future__ import annotations

import math

import numpy as np

from cases.errors import CaseDataError
from cases.model import BUS_SLACK, Case
from modelgen.devices.ac4a import AC4A
from modelgen.devices.classical import ClassicalMachine
from modelgen.devices.constant_impedance_load import ConstantImpedanceLoad
from modelgen.devices.infinite_bus import InfiniteBus
from modelgen.devices.pss1a import PSS1A
from modelgen.devices.svc_type1 import SVCType1
from modelgen.devices.two_axis import TwoAxisMachine
from modelgen.network import build_ybus
from modelgen.system import DeviceGroup, System, bus_var

__all__ = ["build_system", "terminal"]


def terminal(bus: int) -> dict[str, str]:
    return {"Vre": bus_var(bus, "re"), "Vim": bus_var(bus, "im")}


def _rows(table, buses) -> np.ndarray:
    pos = {int(b): i for i, b in enumerate(table["bus"])}
    return np.array([pos[int(b)] for b in buses], dtype=np.int64)


def build_system(case: Case, *, all_classical: bool = False, include_svc: bool = True,
                 vsup_source: dict[int, str] | None = None, extra_groups=()) -> System:
    """Assemble the DAE of ``case`` (see the module docstring for the rules)."""
    m = case.machines
    omega0 = 2 * math.pi * case.frequency_hz
    two_axis_bus = [] if all_classical else [int(b) for b, k in zip(m["bus"], m["model"]) if k == 1]
    classical_bus = [int(b) for b in m["bus"] if int(b) not in two_axis_bus]
    exc_bus = [] if all_classical else [int(b) for b in case.exciters["bus"]]
    pss_bus = [] if all_classical else [int(b) for b in case.stabilizers["bus"]]
    groups: list[DeviceGroup] = []

    rows = _rows(m, classical_bus)
    groups.append(DeviceGroup(
        ClassicalMachine, [f"G{b}" for b in classical_bus], np.array(classical_bus),
        {"xd1": m["xd1"][rows], "H": m["H"][rows], "D": m["D"][rows], "E": np.zeros(len(rows)),
         "s_ratio": m["mva_base"][rows] / case.base_mva, "omega0": np.full(len(rows), omega0)},
        [{**terminal(b), "Tm": f"G{b}.Tm"} for b in classical_bus]))

    rows = _rows(m, two_axis_bus)
    groups.append(DeviceGroup(
        TwoAxisMachine, [f"G{b}" for b in two_axis_bus], np.array(two_axis_bus),
        {**{k: m[k][rows] for k in ("ra", "xd", "xd1", "xq", "xq1", "Td10", "Tq10", "H", "D")},
         "s_ratio": m["mva_base"][rows] / case.base_mva, "omega0": np.full(len(rows), omega0)},
        [{**terminal(b), "Tm": f"G{b}.Tm", "Efd": f"AVR{b}.VR" if b in exc_bus else f"G{b}.Efd"}
         for b in two_axis_bus]))

    rows = _rows(case.exciters, exc_bus)
    groups.append(DeviceGroup(
        AC4A, [f"AVR{b}" for b in exc_bus], np.array(exc_bus, dtype=np.int64),
        AC4A.from_table(case.exciters, rows),
        [{**terminal(b), "Vref": f"AVR{b}.Vref", "Vs": f"PSS{b}.Vs" if b in pss_bus else f"AVR{b}.Vs"}
         for b in exc_bus],
        flags={"VR": np.zeros(len(rows), dtype=np.int64)}))

    rows = _rows(case.stabilizers, pss_bus)
    groups.append(DeviceGroup(
        PSS1A, [f"PSS{b}" for b in pss_bus], np.array(pss_bus, dtype=np.int64),
        PSS1A.from_table(case.stabilizers, rows),
        [{"omega": f"G{b}.omega"} for b in pss_bus]))

    svc_bus = [] if (all_classical or not include_svc) else [int(b) for b in case.svcs["bus"]]
    rows = _rows(case.svcs, svc_bus)
    vsup_source = vsup_source or {}
    groups.append(DeviceGroup(
        SVCType1, [f"SVC{b}" for b in svc_bus], np.array(svc_bus, dtype=np.int64),
        SVCType1.from_table(case.svcs, rows, case.base_mva),
        [{**terminal(b), "Vref": f"SVC{b}.Vref", "Vsup": vsup_source.get(b, f"SVC{b}.Vsup")}
         for b in svc_bus],
        flags={"BL": np.zeros(len(rows), dtype=np.int64)}))

    buses = case.buses
    load_bus = [int(b) for b, p, q in zip(buses["number"], buses["p_load"], buses["q_load"])
                if p != 0 or q != 0]
    groups.append(DeviceGroup(
        ConstantImpedanceLoad, [f"L{b}" for b in load_bus], np.array(load_bus, dtype=np.int64),
        {"G": np.zeros(len(load_bus)), "B": np.zeros(len(load_bus))},
        [terminal(b) for b in load_bus]))

    slack = [int(b) for b, k in zip(buses["number"], buses["kind"]) if k == BUS_SLACK]
    inf_bus = [b for b in slack if b not in set(int(x) for x in m["bus"])]
    groups.append(DeviceGroup(
        InfiniteBus, [f"INF{b}" for b in inf_bus], np.array(inf_bus, dtype=np.int64),
        {"Ere": np.ones(len(inf_bus)), "Eim": np.zeros(len(inf_bus))},
        [terminal(b) for b in inf_bus]))

    machine_buses = set(int(x) for x in m["bus"]) | set(inf_bus)
    orphan = [int(b) for b, k, pg in zip(buses["number"], buses["kind"], buses["p_gen"])
              if int(b) not in machine_buses and (k != 3 or pg != 0)]
    if orphan:
        raise CaseDataError(f"{case.source}: bus(es) {orphan[:8]}{' ...' if len(orphan) > 8 else ''} generate in "
                            f"the power flow but the case has no machine there; a dynamic model needs machine "
                            f"data (MATPOWER files carry none: use a PST file or a built-in case)")
    groups.extend(extra_groups)
    for g in groups:
        g.model.check_parameters(g.params, g.labels)
    system = System(groups, buses["number"], build_ybus(case), base_mva=case.base_mva,
                    frequency_hz=case.frequency_hz, name=case.name)
    system.refresh_parameters()
    return system
