"""Why our ieee50 inter-area damping differs from the thesis's Table 2.1: a sensitivity study.

Runs the 0.28 Hz Area-1 vs Area-2 mode over the sweep for the shipped case and
for data variants that isolate one modelling difference each.  The variants
are explanations, not the case: the shipped ieee50 is never altered.

    python docs/studies/table21_sensitivity.py
"""
from __future__ import annotations

import numpy as np

from analysis.smallsignal.linearize import linearize
from analysis.smallsignal.modal import modal_analysis
from analysis.steady.operating_point import operating_point
from cases.catalog import load_case
from cases.convert import IEEE50_AC4A_FALLBACK

THESIS = {1400: (8.11, 0.285), 1500: (6.48, 0.279), 1600: (4.14, 0.272), 1700: (1.16, 0.266),
          1800: (-3.00, 0.260), 1900: (-7.91, 0.253)}


def inter_area(case, op_mw):
    res = modal_analysis(linearize(operating_point(case, op_mw)))
    modes = [m for m in res.modes if m.kind == "inter-area" and 0.2 <= m.freq_hz <= 0.33
             and ({"G93", "G110"} & set(m.groups[0] + m.groups[1]))]
    m = min(modes, key=lambda m: abs(m.freq_hz - 0.28))
    return 100 * m.damping, m.freq_hz


def variants():
    base = load_case("ieee50")
    mach = base.machines
    d0 = mach.replace(D=np.where(mach["model"] == "classical", 0.0, mach["D"]))
    keep = {**dict(base.sweep), "rating_rule": "none"}
    exc = base.exciters
    ac4a_all = exc.replace(**{k: np.full(exc.rows, v) for k, v in IEEE50_AC4A_FALLBACK.items()})
    no_pss = base.stabilizers.select(np.zeros(base.stabilizers.rows, bool))
    yield "shipped ieee50 (MVA base scaled)", base
    yield "MVA base of G93/G110 kept (889 MVA)", base.replace(sweep=keep)
    yield "classical machines d_o = 0", base.replace(machines=d0)
    yield "d_o = 0 and MVA base kept", base.replace(machines=d0, sweep=keep)
    yield "d_o = 0, ESAC4A sample exciters on all 7", base.replace(machines=d0, exciters=ac4a_all)
    yield "d_o = 0, no PSS", base.replace(machines=d0, stabilizers=no_pss)


def main():
    ops = sorted(THESIS)
    print("| variant | " + " | ".join(f"2x{p}" for p in ops) + " |")
    print("|---|" + "---|" * len(ops))
    print("| thesis Table 2.1 (SSAT) | " + " | ".join(f"{z:.2f} % @ {f:.3f}" for z, f in THESIS.values()) + " |")
    for label, case in variants():
        row = [inter_area(case, p) for p in ops]
        print(f"| {label} | " + " | ".join(f"{z:.2f} % @ {f:.3f}" for z, f in row) + " |")


if __name__ == "__main__":
    main()
