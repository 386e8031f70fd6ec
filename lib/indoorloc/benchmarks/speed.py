"""Speed of the speed-estimation rig and of its estimators, as rates from one run.

The rig (20 kHz Runge-Kutta of the motor plus the encoder's edges) is timed as
simulated seconds per wall-clock second; the estimators as estimates per second on the
edges of the same 5 V run (24 500 edges/s). Each figure is the best of a few repeats
(the machine is shared).
"""

from __future__ import annotations

import time

import numpy as np

from ..estimators.speed import kalman_speed, least_squares_speed, mt_speed
from ..simulation.motor_rig import run_rig
from . import register_bench


def _best_rate(work: float, func, repeats: int) -> float:
    best = 0.0
    for _ in range(repeats):
        tic = time.perf_counter()
        func()
        best = max(best, work / (time.perf_counter() - tic))
    return best


@register_bench("speed")
def speed_rates(quick: bool = False) -> dict:
    duration = 0.5 if quick else 2.0
    repeats = 1 if quick else 3
    rig = _best_rate(duration, lambda: run_rig(5.0, duration, from_rest=False), repeats)
    run = run_rig(5.0, duration, from_rest=False)
    te, ce, pitch = run.edge_times_s, run.edge_counts, run.rad_per_count
    tk = np.arange(1, round(duration / 1e-3) + 1) * 1e-3
    return {
        "speed_rig_realtime_factor": rig,
        "speed_mt_estimates_per_s": _best_rate(
            tk.size, lambda: mt_speed(te, ce, tk, pitch), repeats
        ),
        "speed_least_squares_estimates_per_s": _best_rate(
            tk.size, lambda: least_squares_speed(te, ce, tk, pitch, 512), repeats
        ),
        "speed_kalman_estimates_per_s": _best_rate(
            tk.size, lambda: kalman_speed(te, ce, tk, pitch, 10e6), repeats
        ),
    }
