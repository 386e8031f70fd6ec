"""UTIAS MRCLAM (Leung et al. 2011) robot files -> a log.

Reads, from one directory, ``Robot<N>_Odometry.dat`` (time, v, omega), ``Robot<N>_
Measurement.dat`` (time, *barcode*, range, bearing), ``Robot<N>_Groundtruth.dat`` (Vicon
time, x, y, theta), ``Landmark_Groundtruth.dat`` and ``Barcodes.dat``.

Traps handled (``shared/datasets/README.md``):

- the second column of the measurement file is a barcode, not a subject number: it is
  mapped through ``Barcodes.dat`` (reading it as a subject puts the landmark 1-4 m off);
- subjects 1-5 are the other robots: their sightings are dropped, not turned into
  landmarks, and counted in ``meta["source"]``;
- the odometry file holds the velocity *commands*; they are kept as ``odometry.csv``
  (the only motion source there is) and flagged as commands;
- a few odometry rows repeat a time stamp; the last command at that time is kept.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..io import Log
from . import need, source_meta

__all__ = ["ROBOT_SUBJECTS", "import_mrclam", "read_dat"]

ROBOT_SUBJECTS = range(1, 6)
"""Subject numbers of the five robots (Leung et al. 2011); 6-20 are landmarks."""


def read_dat(path: Path, ncols: int) -> np.ndarray:
    """A whitespace-separated MRCLAM file with ``#`` header lines, as an (N, ncols) array."""
    try:
        a = np.loadtxt(need(path), comments="#", ndmin=2)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
    if a.shape[1] != ncols:
        raise ValueError(f"{path}: expected {ncols} columns, found {a.shape[1]}")
    return a


def last_per_time(t: np.ndarray) -> np.ndarray:
    """Indices keeping the last row of each run of equal time stamps (t non-decreasing)."""
    return np.flatnonzero(np.append(np.diff(t) != 0, True))


def import_mrclam(src: Path, robot: int = 3) -> Log:
    """Import robot ``robot`` of an MRCLAM dataset directory ``src``."""
    files = {
        "odometry": src / f"Robot{robot}_Odometry.dat",
        "measurement": src / f"Robot{robot}_Measurement.dat",
        "groundtruth": src / f"Robot{robot}_Groundtruth.dat",
        "landmarks": src / "Landmark_Groundtruth.dat",
        "barcodes": src / "Barcodes.dat",
    }
    odo = read_dat(files["odometry"], 3)
    meas = read_dat(files["measurement"], 4)
    gt = read_dat(files["groundtruth"], 4)
    lm = read_dat(files["landmarks"], 5)
    bc = read_dat(files["barcodes"], 2).astype(int)

    barcode_to_subject = {int(b): int(s) for s, b in bc}
    subject = np.array([barcode_to_subject.get(int(b), -1) for b in meas[:, 1]])
    unknown = subject < 0
    of_robots = np.isin(subject, list(ROBOT_SUBJECTS))
    landmark_ids = set(lm[:, 0].astype(int).tolist())
    no_landmark = ~unknown & ~of_robots & ~np.isin(subject, list(landmark_ids))
    keep = ~(unknown | of_robots | no_landmark)

    keep_odo = last_per_time(odo[:, 0])
    keep_gt = last_per_time(gt[:, 0])
    streams = {
        "odometry": pd.DataFrame(
            {"t": odo[keep_odo, 0], "v": odo[keep_odo, 1], "omega": odo[keep_odo, 2]}
        ),
        "landmark_obs": pd.DataFrame(
            {
                "t": meas[keep, 0],
                "landmark_id": subject[keep],
                "range": meas[keep, 2],
                "bearing": meas[keep, 3],
            }
        ),
        "landmarks": pd.DataFrame(
            {
                "landmark_id": lm[:, 0].astype(int),
                "x": lm[:, 1],
                "y": lm[:, 2],
                "std_x": lm[:, 3],
                "std_y": lm[:, 4],
            }
        ),
        "ground_truth": pd.DataFrame(
            {"t": gt[keep_gt, 0], "x": gt[keep_gt, 1], "y": gt[keep_gt, 2], "theta": gt[keep_gt, 3]}
        ),
    }
    notes = [
        "measurement column 2 is a barcode; mapped to subject numbers through Barcodes.dat",
        f"{int(of_robots.sum())} sightings of other robots (subjects 1-5) removed",
        "odometry.csv holds the logged velocity COMMANDS, not encoder measurements; "
        "they lead the true motion by about 0.17 s and overstate it (README)",
        f"{len(odo) - len(keep_odo)} odometry rows with a repeated time removed (last kept)",
        "camera mounting pose unknown: zero offset assumed, landmark_mount_stated = false",
        "ground truth: Vicon motion capture",
    ]
    meta = {
        "sensors": {"camera": {"mount": {"x_m": 0.0, "y_m": 0.0, "theta_rad": 0.0}}},
        "source": source_meta(
            "mrclam",
            list(files.values()),
            notes,
            name=f"UTIAS MRCLAM robot {robot}",
            citation="leung2011mrclam",
            odometry_is_commands=True,
            landmark_mount_stated=False,
            sightings_total=len(meas),
            sightings_of_robots_removed=int(of_robots.sum()),
            sightings_unknown_barcode_removed=int(unknown.sum()),
            sightings_unmapped_subject_removed=int(no_landmark.sum()),
            odometry_repeated_times_removed=len(odo) - len(keep_odo),
        ),
    }
    return Log(meta, streams)
