"""``indoorloc batch`` on a Dask cluster: one worker against two, in the same run.

The workload is the issue's: eight simulated experiment-2 logs (kinematic engine, about
17 minutes of driving each; the recommended estimator takes seconds of CPU on one), so
a log is a task long enough that scheduling does not hide the scaling. The logs are
simulated first (on the cluster, untimed); each worker count then starts its own local
cluster, warms every worker on a log of its own (the first task of a worker pays for
importing the library) and times the batch over all logs into a fresh directory.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from . import register_bench

SCENARIO = "exp2"


def simulate_log(seed: int, out: str) -> dict:
    """Drive :data:`SCENARIO` in the kinematic twin with ``seed`` and write the log to ``out``."""
    from ..logs import write_log
    from ..simulation.scenarios import run_scenario

    write_log(run_scenario(SCENARIO, seed=seed, engine="kinematic"), out)
    return {"log": out}


@register_bench("batch")
def batch_scaling(quick: bool = False) -> dict:
    from ..experiments.batch_logs import run_batch
    from ..experiments.montecarlo import dask_executor, run_trials, trial_seeds

    n = 4 if quick else 8
    rates = {}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        configs = [
            {"seed": s, "out": str(root / "logs" / f"{SCENARIO}_{k}")}
            for k, s in enumerate(trial_seeds(0, n))
        ]
        with dask_executor(workers=2) as ex:
            run_trials(simulate_log, configs, executor=ex, cache=False)
        logs = [c["out"] for c in configs]
        for workers in (1, 2):
            with dask_executor(workers=workers) as ex:
                run_batch(logs[:workers], root / f"warm{workers}", executor=ex, progress=False)
                t0 = time.perf_counter()
                run_batch(logs, root / f"batch{workers}", executor=ex, progress=False)
                rates[workers] = n / (time.perf_counter() - t0)
    return {
        "batch_1_worker_logs_per_s": rates[1],
        "batch_2_workers_logs_per_s": rates[2],
        "batch_2_vs_1_workers_speedup": rates[2] / rates[1],
    }
