"""Gyro bias on real robots: still stretches of public logs (thesis Sec. 4.3's method).

The thesis measured its gyro's mean at rest once (about 0.3 deg/s) and found it stable.
The same can be done on other groups' logs wherever their wheels stand still:

- UCSD ECE276A course robot (``ucsd-20``, ``-21``, ``-23``): encoder counts and a
  100 Hz IMU; the robot stands still at the start and the end of each run;
- robot_localization test bags (Moore & Stouch 2014; ``rl-test1``: Clearpath Husky,
  ``rl-test2``: Jackal): wheel odometry and IMU.

Still stretches are found as :func:`indoorloc.calibration.from_log.still_stops` finds a
log's stops, at least :data:`MIN_STILL_S` long and :data:`MARGIN_S` clear of motion.
The files are read from ``$INDOORLOC_DATA_DIR`` or the project's sibling
``../shared/datasets`` through the project's importers; without either,
:func:`data_dir` is None and callers skip this part (the book builds offline).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pandas as pd

from ..logs import Log
from .from_log import still_stops
from .gyro import allan_deviation, bias_from_stationary

__all__ = [
    "REAL_LOGS",
    "data_dir",
    "load_real_log",
    "real_gyro_bias",
    "still_allan_deviation",
    "still_stretches",
]

MARGIN_S = 0.5
"""Time kept clear of any motion on both sides of a still stretch (ramps, time offsets)."""
MIN_STILL_S = 3.0
"""Shortest stretch used: 3 s at 100 Hz is 300 samples."""

REAL_LOGS = ("ucsd-20", "ucsd-21", "ucsd-23", "rl-test1", "rl-test2")
"""The logs with a gyro, by their names in :data:`indoorloc.datasets.LOGS`."""


def data_dir() -> Path | None:
    """Where the datasets are: ``$INDOORLOC_DATA_DIR``, else ``../shared/datasets`` next
    to the project, else None."""
    env = os.environ.get("INDOORLOC_DATA_DIR")
    if env:
        return Path(env) if Path(env).is_dir() else None
    sibling = Path(__file__).resolve().parents[3].parent / "shared" / "datasets"
    return sibling if sibling.is_dir() else None


def load_real_log(name: str, root: Path | None = None) -> Log:
    """One of :data:`REAL_LOGS`, imported from ``root`` (default :func:`data_dir`)."""
    from ..datasets import LOGS
    from ..logs.importers import run_importer

    if name not in REAL_LOGS:
        raise KeyError(f"no real log with a gyro {name!r}; known: {', '.join(REAL_LOGS)}")
    recipe = LOGS[name]
    root = root or data_dir()
    if root is None:
        raise FileNotFoundError("no dataset directory: set INDOORLOC_DATA_DIR")
    return run_importer(recipe.importer, root / recipe.dataset, **dict(recipe.options))


def still_stretches(log: Log, min_s: float = MIN_STILL_S, margin_s: float = MARGIN_S):
    """Index ranges ``(i0, i1)`` (end exclusive) of the gyro samples in the still
    stretches of ``log`` of at least ``min_s``."""
    stops = still_stops(log, margin_s, min_s)
    return [(int(a), int(b) + 1) for a, b in zip(stops.start, stops.end, strict=True)]


def real_gyro_bias(root: Path | None = None) -> pd.DataFrame:
    """Bias, its standard error and the rate noise of every still stretch of every log.

    Columns (deg at the edge, for the table): ``log``, ``start_s`` (from the log's
    start), ``duration_s``, ``bias_deg_s``, ``std_deg_s`` (white-noise standard error),
    ``noise_deg_s`` (sample scatter), ``adev_1s_deg_s`` (Allan deviation at 1 s, NaN if
    the stretch is too short), ``std_adev_deg_s`` (standard error assuming the noise is
    white from 1 s on: ``adev(1 s) / sqrt(T / 1 s)``; larger than ``std_deg_s`` when
    the noise is correlated over less than a second), ``rate_hz``. A log without a
    still stretch gives one row of NaNs, so that it shows in the table.
    """
    rows = []
    for name in REAL_LOGS:
        log = load_real_log(name, root)
        g = log.gyro
        t, w = g["t"].to_numpy(dtype=float), g["omega_z"].to_numpy(dtype=float)
        t0 = min(float(f["t"].iloc[0]) for f in log.streams.values() if "t" in f)
        stretches = still_stretches(log)
        if not stretches:
            rows.append({"log": name, "start_s": math.nan, "duration_s": 0.0})
        for a, b in stretches:
            est = bias_from_stationary(t[a:b], w[a:b])
            dt = float(np.median(np.diff(t[a:b])))
            m = round(1.0 / dt)
            adev = math.nan
            if 2 * m <= b - a:
                adev = float(allan_deviation(w[a:b], dt, m=[m])[1][0])
            rows.append(
                {
                    "log": name,
                    "start_s": t[a] - t0,
                    "duration_s": est.duration_s,
                    "bias_deg_s": math.degrees(est.bias_rad_s),
                    "std_deg_s": math.degrees(est.std_rad_s),
                    "noise_deg_s": math.degrees(est.noise_std_rad_s),
                    "adev_1s_deg_s": math.degrees(adev),
                    "std_adev_deg_s": math.degrees(adev / math.sqrt(est.duration_s)),
                    "rate_hz": 1.0 / dt,
                }
            )
    return pd.DataFrame(rows)


def still_allan_deviation(log: Log, per_decade: int = 8):
    """Allan deviation of the longest still stretch of ``log``, beside white noise's.

    Returns ``(tau_s, adev_rad_s, white_rad_s)`` up to a quarter of the stretch, where
    ``white_rad_s = sigma sqrt(dt / tau)`` is what uncorrelated samples of the same
    scatter ``sigma`` would give; None when the log has no still stretch.
    """
    stretches = still_stretches(log)
    if not stretches:
        return None
    a, b = max(stretches, key=lambda ab: ab[1] - ab[0])
    t = log.gyro["t"].to_numpy(dtype=float)[a:b]
    w = log.gyro["omega_z"].to_numpy(dtype=float)[a:b]
    dt = float(np.median(np.diff(t)))
    top = math.log10(max(2, w.size // 4))
    m = np.unique(np.round(np.logspace(0, top, max(2, round(top * per_decade)))).astype(int))
    tau, adev = allan_deviation(w, dt, m=m)
    return tau, adev, w.std(ddof=1) * np.sqrt(dt / tau)
