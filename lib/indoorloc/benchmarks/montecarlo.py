"""Monte Carlo throughput on a Dask cluster: one worker against two, in the same run.

The workload is a real trial of the book: experiment 1 of Table 3 over its first metre
(one line driven in the kinematic twin, calibrated, replayed through every method; about
0.2 s of CPU), long enough that scheduling overhead does not hide the scaling and
CPU-bound, so two workers on two cores should come close to twice the rate.
"""

from __future__ import annotations

import itertools
import time

from . import register_bench

TRIAL_LENGTH_M = 1.0
"""Length of the experiment-1 line each trial drives (the full line is 3 m)."""


@register_bench("montecarlo")
def dask_scaling(quick: bool = False) -> dict:
    from ..experiments.montecarlo import dask_executor, run_trials, trial_seeds
    from ..experiments.table3 import EXP1_LINES, table3_trial

    n = 8 if quick else 24
    lines = itertools.cycle(EXP1_LINES)
    configs = [
        {"experiment": "experiment1", "seed": s, "line": next(lines), "length_m": TRIAL_LENGTH_M}
        for s in trial_seeds(0, n)
    ]
    rates = {}
    for workers in (1, 2):
        with dask_executor(workers=workers) as ex:
            run_trials(table3_trial, configs[:workers], executor=ex, cache=False)  # warm
            t0 = time.perf_counter()
            run_trials(table3_trial, configs, executor=ex, cache=False)
            rates[workers] = n / (time.perf_counter() - t0)
    return {
        "dask_1_worker_trials_per_s": rates[1],
        "dask_2_workers_trials_per_s": rates[2],
        "dask_2_vs_1_workers_speedup": rates[2] / rates[1],
    }
