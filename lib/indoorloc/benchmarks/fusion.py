"""Speed of the EKF: online API, the same equations through filterpy, and the batch mode.

All three rates come from one run on the same messages (a matched-noise log with
wheels and gyro at 50 Hz and Northstar at 10 Hz, stops included). A *step* is one
message applied to one filter: ``process(msg)`` online, one filter's share of a
lockstep message in the batch. ``filterpy_ekf`` is :class:`~indoorloc.fusion.ekf.
FilterpyEKF`: the same message handling with the matrix algebra done by
``filterpy.kalman.ExtendedKalmanFilter``. Each rate is the best of a few repeats (the
least disturbed by other processes on a shared machine).
"""

from __future__ import annotations

import time

import numpy as np

from ..experiments.consistent_filter import MatchedConfig, matched_log
from ..fusion.base import make, start_pose
from ..fusion.batch import run_logs
from . import register_bench

STREAMS = ("wheels", "gyro", "beacon")


def _online_rate(log, method: str, msgs, repeats: int) -> float:
    best = 0.0
    t0, p0 = start_pose(log)
    for _ in range(repeats):
        est = make(method, log)
        est.start(t0, p0)
        tic = time.perf_counter()
        for m in msgs:
            est.process(m)
        best = max(best, len(msgs) / (time.perf_counter() - tic))
    return best


@register_bench("fusion")
def fusion_rates(quick: bool = False) -> dict:
    cfg = MatchedConfig(duration_s=20.0 if quick else 120.0, stop_every_s=10.0, stop_s=3.0)
    log = matched_log(np.random.default_rng(0), cfg)
    msgs = list(log.messages(STREAMS))
    repeats = 1 if quick else 3
    ekf = _online_rate(log, "ekf", msgs, repeats)
    filterpy_ekf = _online_rate(log, "ekf_filterpy", msgs, repeats)
    n_runs = 200 if quick else 500
    logs = [log] * n_runs  # the schedule and arithmetic are what is timed
    batched = 0.0
    for _ in range(repeats):
        tic = time.perf_counter()
        out = run_logs(logs, history=False)
        batched = max(batched, out["steps"] / (time.perf_counter() - tic))
    return {
        "ekf_steps_per_s": ekf,
        "filterpy_ekf_steps_per_s": filterpy_ekf,
        "batched_steps_per_s": batched,
        "ekf_speedup_vs_filterpy": ekf / filterpy_ekf,
    }
