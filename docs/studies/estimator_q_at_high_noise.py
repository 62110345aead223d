"""Case C at sigma = 0.05 pu: the estimator's process noise Q against the PMU noise R = sigma^2.

Runs the demo's fault-bus33 case C (2x1800 MW, the TISO of a demo report) with Q = 0.001^2 (the
co-simulation's value before Q followed R), Q = 0.1 sigma^2 and Q = sigma^2 (the default now), and
prints the identified post-fault damping, the estimator's MAPE outside the fault-on frames and V_sup
after the fault (docs/validation.md section 6).

    python docs/studies/estimator_q_at_high_noise.py REPORT_DIR/tiso_sdc.json
"""
from __future__ import annotations

import dataclasses
import sys

import analysis.studies.case_studies as cs


def main(controller: str, sigma: float = 0.05) -> None:
    original = cs.load_loop_config
    task = {"scenario": "fault-bus33", "kind": "C", "controller": controller, "noise": sigma}
    for label, q in (("Q = 0.001^2", 0.001 ** 2), ("Q = 0.1 sigma^2", 0.1 * sigma ** 2), ("Q = sigma^2", None)):
        cs.load_loop_config = lambda t, q=q: dataclasses.replace(original(t), q=q)
        try:
            row = cs.run_task(dict(task))
        finally:
            cs.load_loop_config = original
        print(f"{label:16s} damping {100 * row['damping']:6.2f} %  MAPE outside fault-on "
              f"{row['mape_percent_fault_off']:6.3f} %  V_sup RMS after {row['vsup_rms_after']:.4f} pu, "
              f"at a limit {100 * row['vsup_at_limit_after']:.1f} % of frames", flush=True)


if __name__ == "__main__":
    main(sys.argv[1])
