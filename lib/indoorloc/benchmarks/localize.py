"""Speed of ``indoorloc localize`` with the default estimator, end to end.

The log is a 20-minute wheel-and-laser log like the one that motivated the default
(:func:`~indoorloc.experiments.consistent_filter.held_out_log`: wheel speeds at 50 Hz,
range-bearing sightings at 5 Hz; about 70k messages). *End to end* is what the command
does after reading the files: build the estimator for the log (its self-calibration
included), replay every message, build the estimate table. The baseline in the same
run is filterpy's EKF (:class:`~indoorloc.fusion.ekf.FilterpyEKF`, method
``ekf_filterpy``) over the same log the same way. Each rate is the best of a few repeats;
the default's first run is reported on its own (``localize_first_run_s``): in a fresh
interpreter it loads the EKF's compiled kernels from numba's cache. Without a cache (a
fresh install) they are compiled first: ``localize_cold_start_s`` is a fresh interpreter
with an empty cache running the default over a 2-minute log, imports included.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

from ..experiments.consistent_filter import held_out_log
from ..fusion import DEFAULT_METHOD, localize, make
from . import register_bench

NOT_MESSAGES = ("ground_truth", "landmarks")


def _rate(log, method: str, repeats: int) -> tuple[float, float]:
    """(best rate in messages per second, wall time of the first run)."""
    n = sum(len(f) for name, f in log.streams.items() if name not in NOT_MESSAGES)
    walls = []
    for _ in range(repeats):
        tic = time.perf_counter()
        localize(log, make(method, log))
        walls.append(time.perf_counter() - tic)
    return n / min(walls), walls[0]


COLD_START = """
from indoorloc.experiments.consistent_filter import held_out_log
from indoorloc.fusion import DEFAULT_METHOD, localize
localize(held_out_log(0, duration_s=120.0), DEFAULT_METHOD)
"""


def _cold_start_s() -> float:
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        tic = time.perf_counter()
        subprocess.run([sys.executable, "-c", COLD_START], check=True, env=env)
        return time.perf_counter() - tic


@register_bench("localize")
def localize_rates(quick: bool = False) -> dict:
    log = held_out_log(0, duration_s=120.0 if quick else 1200.0)
    default, first_s = _rate(log, DEFAULT_METHOD, 2 if quick else 3)
    filterpy, _ = _rate(log, "ekf_filterpy", 1 if quick else 2)
    return {
        "localize_messages": sum(
            len(f) for name, f in log.streams.items() if name not in NOT_MESSAGES
        ),
        "localize_messages_per_s": default,
        "localize_first_run_s": first_s,
        "localize_cold_start_s": _cold_start_s(),
        "localize_filterpy_ekf_messages_per_s": filterpy,
        "localize_speedup_vs_filterpy": default / filterpy,
    }
