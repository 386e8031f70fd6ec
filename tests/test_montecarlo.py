"""The Monte Carlo runner: same results on every executor, seeds, cache."""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor

import numpy as np
import pytest

from indoorloc.experiments.montecarlo import TrialCache, dask_executor, run_trials, trial_seeds
from indoorloc.experiments.odometry import odometry_drift_trial

CONFIGS = [{"seed": s, "distance_m": 5.0} for s in trial_seeds(7, 6)]


def test_seeds_are_reproducible_and_distinct():
    assert trial_seeds(7, 6) == trial_seeds(7, 6)
    assert len(set(trial_seeds(7, 100))) == 100
    assert trial_seeds(8, 3) != trial_seeds(7, 3)


def test_results_are_identical_on_every_executor(tmp_path):
    serial = [odometry_drift_trial(**c) for c in CONFIGS]
    with ThreadPoolExecutor(2) as ex:
        threads = run_trials(odometry_drift_trial, CONFIGS, executor=ex, cache=False)
    with ProcessPoolExecutor(2) as ex:
        procs = run_trials(odometry_drift_trial, CONFIGS, executor=ex, cache=False)
    default = run_trials(odometry_drift_trial, CONFIGS, cache=False)
    assert serial == threads == procs == default


def test_dask_local_cluster_on_loopback_gives_the_same_results():
    pytest.importorskip("distributed")
    with dask_executor(workers=2) as ex:
        dask = run_trials(odometry_drift_trial, CONFIGS, executor=ex, cache=False)
    assert dask == [odometry_drift_trial(**c) for c in CONFIGS]


def test_cache_runs_each_configuration_once(tmp_path):
    calls = []

    def counted(seed, **kw):
        calls.append(seed)
        return odometry_drift_trial(seed, **kw)

    store = TrialCache(tmp_path)
    first = run_trials(counted, CONFIGS, executor=ThreadPoolExecutor(1), cache=store)
    again = run_trials(counted, CONFIGS, executor=ThreadPoolExecutor(1), cache=store)
    assert first == again
    assert sorted(calls) == sorted(c["seed"] for c in CONFIGS)
    changed = [{**CONFIGS[0], "distance_m": 6.0}]
    run_trials(counted, changed, executor=ThreadPoolExecutor(1), cache=store)
    assert len(calls) == len(CONFIGS) + 1


def test_torn_cache_file_is_recomputed(tmp_path):
    store = TrialCache(tmp_path)
    key = store.key(odometry_drift_trial, CONFIGS[0])
    store.put(key, {"x": 1})
    store._path(key).write_text('{"result": ')
    assert store.get(key) is None


def test_drift_grows_like_the_square_root_of_distance_cubed():
    # Independent wheel slips: heading is a random walk, lateral error its integral, so
    # the position error's spread grows like distance^1.5. Check the ratio over 4x distance.
    seeds = trial_seeds(1, 300)
    spread = []
    for d in (5.0, 20.0):
        err = [odometry_drift_trial(s, distance_m=d)["position_error_m"] for s in seeds]
        spread.append(np.sqrt(np.mean(np.square(err))))
    assert spread[1] / spread[0] == pytest.approx(4.0**1.5, rel=0.2)
