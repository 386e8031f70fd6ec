"""UCSD ECE276A skid-steer robot (``EncodersNN.npz`` + ``ImuNN.npz``) -> a log.

``counts`` (4 x N) are ticks per sample for the FR, FL, RR, RL wheels at about 40 Hz;
the IMU's ``angular_velocity`` (3 x N, rad/s) runs at about 100 Hz. No ground truth.

The robot has four wheels, skid-steered; the log format (and the thesis) model two.
Each side's travel is taken as the mean of its front and rear wheel. The importer
writes the *sum* of a side's two wheels as that side's cumulative count and gives the
robot 2 x 360 ticks per revolution, so ``ticks * metres_per_tick`` is exactly the mean
travel and the counts stay integers. Skidding makes the effective track wider than the
geometric one: :data:`WHEELBASE_M` is a starting point for calibration, not a measurement.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pandas as pd

from ..io import Log
from . import need, source_meta

__all__ = ["COUNTS_PER_REV", "WHEELBASE_M", "WHEEL_DIAMETER_M", "import_ucsd"]

COUNTS_PER_REV = 360
"""Encoder counts per wheel revolution (RobotConfiguration.pdf)."""
WHEEL_DIAMETER_M = 0.254
"""Wheel diameter (RobotConfiguration.pdf: 254 mm)."""
WHEELBASE_M = 0.3937
"""Geometric track: midway between the 311.15 mm inner and 476.25 mm outer wheel spans
of RobotConfiguration.pdf."""
FR, FL, RR, RL = range(4)  # row order of ``counts`` (RobotConfiguration.pdf)


def _load(path: Path, keys: tuple[str, ...]) -> dict[str, np.ndarray]:
    need(path)
    # Our own file handle: np.load leaves its own open when a foreign file fails to load.
    try:
        with path.open("rb") as f:
            z = np.load(f)
            if not hasattr(z, "files"):
                raise ValueError("a single array, not an archive")
            arrays = {k: np.asarray(z[k]) for k in z.files}
    except (OSError, EOFError, ValueError, zipfile.BadZipFile) as exc:
        # a truncated or foreign file: numpy and zipfile raise all of these
        raise ValueError(f"{path}: not a readable .npz archive ({exc})") from None
    missing = [k for k in keys if k not in arrays]
    if missing:
        raise ValueError(f"{path}: missing array(s) {', '.join(missing)}; has {list(arrays)}")
    return {k: arrays[k] for k in keys}


def import_ucsd(src: Path, run: int = 20) -> Log:
    """Import run ``run`` (``Encoders<run>.npz``, ``Imu<run>.npz``) from directory ``src``."""
    enc_path, imu_path = src / f"Encoders{run}.npz", src / f"Imu{run}.npz"
    enc = _load(enc_path, ("counts", "time_stamps"))
    imu = _load(imu_path, ("angular_velocity", "time_stamps"))
    counts = enc["counts"].astype(np.int64)
    if counts.ndim != 2 or counts.shape[0] != 4 or counts.shape[1] != enc["time_stamps"].size:
        raise ValueError(f"{enc_path}: counts must be 4 x {enc['time_stamps'].size}")
    w = imu["angular_velocity"]
    if w.ndim != 2 or w.shape[0] != 3 or w.shape[1] != imu["time_stamps"].size:
        raise ValueError(f"{imu_path}: angular_velocity must be 3 x {imu['time_stamps'].size}")
    wheels = pd.DataFrame(
        {
            "t": enc["time_stamps"].astype(float),
            "ticks_left": np.cumsum(counts[FL] + counts[RL]),
            "ticks_right": np.cumsum(counts[FR] + counts[RR]),
        }
    )
    gyro = pd.DataFrame({"t": imu["time_stamps"].astype(float), "omega_z": w[2].astype(float)})
    robot = {
        "wheel_diameter_m": WHEEL_DIAMETER_M,
        "wheelbase_m": WHEELBASE_M,
        "encoder_ticks_per_rev": 2 * COUNTS_PER_REV,
        "gear_ratio": 1.0,
    }
    notes = [
        "four-wheel skid steer: each side's count is the SUM of its front and rear wheel "
        f"and the robot has 2 x {COUNTS_PER_REV} ticks/rev, i.e. the mean of the two wheels",
        f"wheelbase_m {WHEELBASE_M} is the geometric track; skidding makes the effective "
        "one wider: calibrate it",
        "gyro.csv: IMU angular_velocity z (rad/s), raw (bias included)",
        "no ground truth",
    ]
    meta = {
        "robot": robot,
        "sensors": {"gyro": {"mount": {"x_m": 0.0, "y_m": 0.0, "theta_rad": 0.0}}},
        "source": source_meta(
            "ucsd",
            [enc_path, imu_path],
            notes,
            name=f"UCSD ECE276A robot, run {run}",
            citation="ucsd276a",
        ),
    }
    return Log(meta, {"wheels": wheels, "gyro": gyro})
