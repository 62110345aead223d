"""The thesis study's constants: its published tables, its signals, its design points, its critical mode.

Every number here is quoted from the thesis ("Dynamic State Estimation of FACTS", 2018) with its
table or equation; the code that compares our results with them imports them from here, and no
library module below :mod:`analysis.studies` knows them.  The thesis's PMU placement is case data
(``cases/ieee50/pmus.txt``, section 3.4).
"""
from __future__ import annotations

__all__ = ["THESIS_TABLE_2_1", "THESIS_TABLE_2_3", "THESIS_TABLE_2_4_NEW_SIGNAL", "THESIS_TABLE_3_1",
           "THESIS_TABLE_4_1_CONVENTIONAL", "ANGLE_SIGNAL", "DESIGN_OPS", "HOLD_OPS", "DESIGN_ZETA", "MAIN_SCENARIOS",
           "CASE_STUDY_SCENARIOS", "SWEPT_MACHINES", "THESIS_AREA_2", "PLOT_CHANNELS", "thesis_mode"]

#: Table 2.1: open-loop critical inter-area mode, op (MW per swept machine) -> (damping, Hz).
THESIS_TABLE_2_1 = {1400: (0.0811, 0.285), 1500: (0.0648, 0.279), 1600: (0.0414, 0.272),
                    1700: (0.0116, 0.266), 1800: (-0.0300, 0.260), 1900: (-0.0791, 0.253)}

THESIS_TABLE_2_3 = {1600: (0.0413, 0.0800, 0.1709), 1700: (0.0115, 0.0493, 0.1968),
                    1800: (-0.0301, 0.0011, 0.1573)}   # no SDC, remote lost, both signals
THESIS_TABLE_4_1_CONVENTIONAL = (0.0964, 0.26)
THESIS_TABLE_2_4_NEW_SIGNAL = {1600: 0.2138, 1700: 0.2452, 1800: 0.1618}
ANGLE_SIGNAL = "th93+th110-th137-th140"        # eq. 2.26
DESIGN_OPS = (1600, 1700, 1800)
#: Issue 11: the design must also hold 2x1900 MW stable, both signals and remote lost (the thesis
#: does not claim it); the full-model refinement keeps it stable there, the report checks it.
HOLD_OPS = (1900,)
DESIGN_ZETA = 0.12     # LMI design: damping of every design-plant mode with both signals
#: Thesis Table 3.1: (alpha, beta, MAPE %, MAE rad).
THESIS_TABLE_3_1 = ((0.8, 0.1, 0.0601, 0.0012), (0.9, 0.9, 0.0723, 0.0019), (0.5, 0.5, 0.0994, 0.0059),
                    (0.1, 0.1, 0.7245, 0.0460), (0.1, 0.9, 6.39, 0.1934))
#: The machines the thesis's stress sweep raises together (section 2.3).
SWEPT_MACHINES = ("G93", "G110")
#: The Area-2 machines the critical mode swings G93/G110 against (section 2.4, Figure 2.3).
THESIS_AREA_2 = ("G137", "G139", "G140")
#: Section 4.2: the faults of the case studies, and the two the report plots first.
CASE_STUDY_SCENARIOS = ("fault-bus7", "fault-bus33", "fault-bus67", "fault-bus142")
MAIN_SCENARIOS = ("fault-bus7", "fault-bus33")
#: The channels the thesis's time plots show: G93's rotor angle and G139's active power (Ch. 4).
PLOT_CHANNELS = ("G93.delta_rel", "G139.P")



def thesis_mode(res, band=(0.2, 0.35), area1=SWEPT_MACHINES, area2=None):
    """The thesis's critical mode: the least-damped inter-area mode in ``band`` that swings one of
    ``area1`` (:func:`analysis.smallsignal.modal.select_mode`; ``ModeNotFound`` lists the nearest).

    With ``area2`` (e.g. :data:`THESIS_AREA_2`) the mode must also have the thesis's shape
    (Figure 2.3): every machine of ``area1`` in one coherent group and at least one of ``area2``
    in the other.  When no mode has it, ``ModeNotFound`` says so and lists the three inter-area
    modes nearest the band (damping, frequency, groups).
    """
    from analysis.smallsignal.modal import ModeNotFound, select_mode
    if not area2:
        return select_mode(res, band_hz=band, machines=area1)
    a1, a2 = set(area1), set(area2)

    def opposed(m):
        g0, g1 = set(m.groups[0]), set(m.groups[1])
        return (a1 <= g0 and a2 & g1) or (a1 <= g1 and a2 & g0)

    cands = [m for m in res.modes if m.kind == "inter-area" and band[0] <= m.freq_hz <= band[1] and opposed(m)]
    if cands:
        return min(cands, key=lambda m: m.damping)
    nearest = sorted((m for m in res.modes if m.kind == "inter-area"),
                     key=lambda m: (max(band[0] - m.freq_hz, m.freq_hz - band[1], 0.0), m.damping))[:3]
    listed = "; ".join(f"{100 * m.damping:.2f} % @ {m.freq_hz:.3f} Hz ({', '.join(m.groups[0][:4])} vs "
                       f"{', '.join(m.groups[1][:4])})" for m in nearest) or "none"
    raise ModeNotFound(f"no inter-area mode in {band[0]:g}-{band[1]:g} Hz with {', '.join(sorted(a1))} against "
                       f"{', '.join(sorted(a2))} (the thesis's critical-mode shape, Figure 2.3); nearest "
                       f"inter-area modes: {listed}")
