"""A Monte Carlo runner: many seeded trials on any ``concurrent.futures`` executor, cached.

The thesis reports each figure from one run. Here a figure comes from many seeds, and
the runner makes that cheap and safe:

- **any executor**: a local process pool by default; a Dask cluster's
  ``Client.get_executor()`` (or any other :class:`concurrent.futures.Executor`) when the
  user has one. The trial function must be a picklable module-level function;
- **identical results whatever the executor**: every trial is a pure function of its
  configuration (seeds included) and results come back in configuration order;
- **progress** with tqdm when the run is interactive (a terminal), silent otherwise, so
  book builds do not write progress bars to stderr;
- **a cache keyed by the parameters and the library's source**: a trial runs once per
  (function, configuration, code version); editing any module of the library invalidates
  the cache, so a cached figure is never stale.

Example, with Dask::

    from distributed import Client, LocalCluster
    with LocalCluster(n_workers=2, threads_per_worker=1) as cluster, Client(cluster) as client:
        results = run_trials(my_trial, configs, executor=client.get_executor())
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from functools import cache
from pathlib import Path

import numpy as np
from tqdm import tqdm

__all__ = ["TrialCache", "code_version", "run_trials", "trial_seeds"]

PACKAGE_ROOT = Path(__file__).resolve().parents[1]


def trial_seeds(seed: int, n: int) -> list[int]:
    """``n`` independent 32-bit seeds derived from ``seed`` (numpy SeedSequence spawning)."""
    children = np.random.SeedSequence(seed).spawn(n)
    return [int(c.generate_state(1)[0]) for c in children]


@cache
def code_version() -> str:
    """Hash of every Python source file of the library (the cache's invalidation key)."""
    h = hashlib.sha256()
    for path in sorted(PACKAGE_ROOT.rglob("*.py")):
        h.update(str(path.relative_to(PACKAGE_ROOT)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def default_cache_dir() -> Path:
    """``$INDOORLOC_CACHE_DIR`` if set, else ``.cache/indoorloc`` under the working directory."""
    return Path(os.environ.get("INDOORLOC_CACHE_DIR", Path.cwd() / ".cache" / "indoorloc"))


class TrialCache:
    """Results on disk, one JSON file per (function, configuration, code version)."""

    def __init__(self, directory: str | Path | None = None):
        self.directory = Path(directory) if directory is not None else default_cache_dir()

    def key(self, func: Callable, config: dict) -> str:
        blob = json.dumps(
            {"f": f"{func.__module__}.{func.__qualname__}", "c": config, "v": code_version()},
            sort_keys=True,
            default=repr,
        )
        return hashlib.sha256(blob.encode()).hexdigest()

    def _path(self, key: str) -> Path:
        return self.directory / key[:2] / f"{key}.json"

    def get(self, key: str):
        path = self._path(key)
        if not path.exists():
            return None
        try:
            return json.loads(path.read_text())["result"]
        except (json.JSONDecodeError, KeyError):
            return None  # a torn write from an interrupted run: recompute

    def put(self, key: str, result) -> None:
        path = self._path(key)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps({"result": result}))
        tmp.replace(path)  # atomic: concurrent runs never read half a file


def run_trials(
    trial: Callable[..., dict],
    configs: Sequence[dict],
    executor: Executor | None = None,
    cache: TrialCache | bool | None = True,
    progress: bool | None = None,
    desc: str | None = None,
) -> list:
    """Run ``trial(**config)`` for every configuration; results in configuration order.

    Parameters
    ----------
    trial
        Module-level function returning a JSON-serialisable result.
    configs
        One dict of keyword arguments per trial (seeds included: see :func:`trial_seeds`).
    executor
        Any :class:`concurrent.futures.Executor`; default: a process pool over all cores
        (created and shut down here). Pass ``Client.get_executor()`` for Dask.
    cache
        True (default directory), False/None (no cache) or a :class:`TrialCache`.
    progress
        Show a tqdm bar; default: only when stderr is a terminal.
    """
    store = TrialCache() if cache is True else (cache or None)
    keys = [store.key(trial, c) if store else None for c in configs]
    results: list = [store.get(k) if store else None for k in keys]
    todo = [i for i, r in enumerate(results) if r is None]
    if progress is None:
        progress = sys.stderr.isatty()
    bar = tqdm(
        total=len(configs), initial=len(configs) - len(todo), desc=desc, disable=not progress
    )
    own = executor is None and len(todo) > 1
    pool = ProcessPoolExecutor(max_workers=os.cpu_count()) if own else executor
    try:
        if pool is None:
            for i in todo:
                results[i] = _normalise(trial(**configs[i]))
                bar.update()
        else:
            futures = {pool.submit(trial, **configs[i]): i for i in todo}
            for fut in as_completed(futures):
                i = futures[fut]
                results[i] = _normalise(fut.result())
                bar.update()
        if store:
            for i in todo:
                store.put(keys[i], results[i])
    finally:
        bar.close()
        if own:
            pool.shutdown()
    return results


def _normalise(result):
    """Round-trip through JSON so cached and fresh results are the same objects."""
    return json.loads(json.dumps(result))
