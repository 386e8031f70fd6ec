"""Monte Carlo throughput on a Dask cluster: one worker against two, in the same run."""

from __future__ import annotations

import time

from . import register_bench

# A trial long enough (~0.2 s) that scheduling overhead does not hide the scaling.
TRIAL_DISTANCE_M = 8000.0


@register_bench("montecarlo")
def dask_scaling(quick: bool = False) -> dict:
    from distributed import Client, LocalCluster

    from ..experiments.montecarlo import run_trials, trial_seeds
    from ..experiments.odometry import odometry_drift_trial

    n = 8 if quick else 24
    configs = [{"seed": s, "distance_m": TRIAL_DISTANCE_M} for s in trial_seeds(0, n)]
    rates = {}
    for workers in (1, 2):
        with (
            LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address=None,
            ) as cluster,
            Client(cluster) as client,
        ):
            ex = client.get_executor()
            run_trials(odometry_drift_trial, configs[:workers], executor=ex, cache=False)  # warm
            t0 = time.perf_counter()
            run_trials(odometry_drift_trial, configs, executor=ex, cache=False)
            rates[workers] = n / (time.perf_counter() - t0)
    return {
        "dask_1_worker_trials_per_s": rates[1],
        "dask_2_workers_trials_per_s": rates[2],
        "dask_2_vs_1_workers_speedup": rates[2] / rates[1],
    }
