"""A Monte Carlo runner: many seeded trials on any ``concurrent.futures`` executor, cached.

The thesis reports each figure from one run. Here a figure comes from many seeds, and
the runner makes that cheap and safe:

- **any executor**: a local process pool by default; a Dask cluster's
  ``Client.get_executor()`` (or any other :class:`concurrent.futures.Executor`) when the
  user has one. The trial function must be a picklable module-level function.
  :func:`dask_executor` starts or reaches a cluster, and :func:`default_executor` makes an
  executor the default of every :func:`run_trials` call inside it (how ``indoorloc run
  --workers N`` / ``--scheduler ADDR`` reach every Monte Carlo experiment);
- **identical results whatever the executor**: every trial is a pure function of its
  configuration (seeds included) and results come back in configuration order;
- **progress** with tqdm when the run is interactive (a terminal), silent otherwise, so
  book builds do not write progress bars to stderr;
- **a cache keyed by the parameters and the library's source**: a trial runs once per
  (function, configuration, code version); editing any module of the library invalidates
  the cache, so a cached figure is never stale.

Example, with Dask::

    with dask_executor(workers=2) as ex:  # or scheduler="tcp://host:8786"
        results = run_trials(my_trial, configs, executor=ex)
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from contextvars import ContextVar
from functools import cache
from pathlib import Path

import numpy as np
from tqdm import tqdm

__all__ = [
    "TrialCache",
    "code_version",
    "dask_executor",
    "default_executor",
    "run_trials",
    "trial_seeds",
]

PACKAGE_ROOT = Path(__file__).resolve().parents[1]

SCHEDULER_TIMEOUT_S = 10
"""How long :func:`dask_executor` waits for a scheduler given by address."""

_DEFAULT_EXECUTOR: ContextVar[Executor | None] = ContextVar("default_executor", default=None)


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


@contextmanager
def dask_executor(workers: int | None = None, scheduler: str | None = None) -> Iterator:
    """An executor on a Dask cluster, shut down on exit; None when neither is given.

    ``workers``: a local cluster of that many worker processes of one thread each (the
    trials are CPU-bound numpy, so one thread a process keeps them from competing for a
    core). ``scheduler``: the cluster a user started (``dask scheduler`` and ``dask
    worker``) at this address, e.g. ``tcp://10.0.0.5:8786``; its workers must import
    this library and see the same files at the same paths.
    """
    if workers is not None and scheduler is not None:
        raise ValueError("give a number of local workers or a scheduler address, not both")
    if workers is None and scheduler is None:
        yield None
        return
    from distributed import Client, LocalCluster

    if scheduler is None:
        if workers < 1:
            raise ValueError(f"--workers must be at least 1, found {workers}")
        cluster = LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=":0",  # any free port: another cluster may hold the default
            silence_logs=logging.ERROR,  # not its start-up and shut-down chatter
        )
        client = Client(cluster)
    else:
        cluster = None
        try:
            client = Client(scheduler, timeout=SCHEDULER_TIMEOUT_S)
        except OSError as exc:  # TimeoutError included: nothing answers at that address
            raise ValueError(f"no Dask scheduler reachable at {scheduler}: {exc}") from None
    try:
        yield client.get_executor()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


@contextmanager
def default_executor(executor: Executor | None) -> Iterator[Executor | None]:
    """Make ``executor`` what :func:`run_trials` uses when called without one (None: its
    own process pool), inside the ``with`` block."""
    token = _DEFAULT_EXECUTOR.set(executor)
    try:
        yield executor
    finally:
        _DEFAULT_EXECUTOR.reset(token)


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
        Any :class:`concurrent.futures.Executor`; default: the one set by
        :func:`default_executor`, else a process pool over all cores (created and shut
        down here). Pass ``Client.get_executor()`` (:func:`dask_executor`) for Dask.
    cache
        True (default directory), False/None (no cache) or a :class:`TrialCache`.
    progress
        Show a tqdm bar; default: only when stderr is a terminal.
    """
    executor = executor if executor is not None else _DEFAULT_EXECUTOR.get()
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
