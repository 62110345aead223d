"""Run-size limits and guard defaults, checked before any work (import-light, so the command
line can state them in its help).

A run past them would take hours and exhaust memory (an unbounded sample rate or
``t_end`` used to grow memory by hundreds of MB/s until the machine gave up);
:func:`analysis.dynamics.simulate.check_run_size` refuses it with a message instead.
"""

__all__ = ["MAX_STEPS", "MAX_SAMPLES", "MAX_SAMPLE_RATE", "MAX_FRAME_BYTES", "DEFAULT_MAX_BLIND_FRAMES"]

#: Integration steps per run (``t_end / dt``).
MAX_STEPS = 10_000_000
#: Output frames per run (``t_end * sample_rate``).
MAX_SAMPLES = 10_000_000
#: Output frames per second (PMUs report at most a few hundred).
MAX_SAMPLE_RATE = 10_000.0
#: Bytes of recorded frames (unknowns and inputs, float64) per run.
MAX_FRAME_BYTES = 4 * 2 ** 30
#: Consecutive PMU frames with too few channels for observability that the tracking
#: estimator still updates from (:class:`analysis.estimation.estimator.BlindGuard`); 5 frames = 50 ms at 100 frames/s.
DEFAULT_MAX_BLIND_FRAMES = 5
