"""University of Canterbury ENMT482 TurtleBot log (``data.csv`` + ``beacon_map.csv``) -> a log.

``data.csv`` has one row per time stamp, or two when two fiducial markers are seen at
once: the commands, the RTAB-Map SLAM pose (``map_*``), the on-board odometry pose
(``odom_*``, encoders + gyro) and the marker's pose in the camera frame (x forward, y
left, theta anticlockwise).

What the importer makes of it:

``odometry.csv``
    body speed and yaw rate from successive on-board odometry poses (the arc through
    each pair, so that "exact" integration rebuilds the path; a measurement,
    unlike the commands, which run about 0.3 s ahead and overstate omega by about 28 %;
    they are kept as the extra columns ``v_command`` and ``omega_command``). The motion
    over ``(t_k-1, t_k]`` is stamped ``t_k``, the interval a dead reckoner applies a
    message to (:class:`indoorloc.fusion.odometry.MotionSource`).
``beacon.csv``
    one absolute fix per marker sighting, the camera pose in the map frame,
    ``marker_in_map (+) inverse(marker_in_camera)``: the real stand-in for a Northstar fix.
    Its variances carry the marker map covariance to the camera (first order). That
    alone explains how far two markers seen at the same instant disagree (212 pairs:
    mean ``d^2 / (var_1 + var_2)`` of 0.85, 1.04, 0.78 for x, y, theta), so no
    range-dependent term is added; column ``range`` (distance to the marker) is kept
    for estimators that want one.
``meta.toml`` ``[sensors.beacon.markers]``
    the map of the markers seen (pose and 3x3 covariance of each,
    :func:`indoorloc.fusion.marker_map.marker_table`), for a filter that carries each
    marker's map error as a state (:class:`indoorloc.fusion.marker_map.MarkerMapEKF`),
    and for :func:`indoorloc.fusion.marker_map.point_landmarks`, which turns each
    sighting (``beacon_id``, ``rel_x``, ``rel_y``) into a point landmark, range and
    bearing against the marker's mapped position, in place of the full-pose fix.
``ground_truth.csv``
    the SLAM pose, one row per time, with ``jump = 1`` where its step disagrees with the
    on-board odometry's step by more than :data:`JUMP_M` or :data:`JUMP_RAD` (the
    reference relocalises near identical desks).

Traps handled: ``beacon_map.csv`` is not ordered by id (looked up by id); rows that
share a time are split between streams, not dropped; the camera's offset from the base
is not stated: a zero mounting pose with ``[source] beacon_mount_stated = false``, so
that :func:`indoorloc.report.prepare` estimates it from the log
(:func:`indoorloc.calibration.mount.calibrate_mount`). The marker map and the SLAM pose
place the robot where its camera is (``[source] reference_point = "beacon"``): at a zero
mount the fixes sit within 5 mm of the SLAM pose in its own frame (median), while the
odometry puts the camera about 13 cm behind the axle (the "Real robots" chapter measures
both), so an estimate is scored at the camera's point.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ...fusion.marker_map import marker_table
from ...geometry import compose, inverse, relative, wrap_angle
from ..io import Log
from . import read_table, source_meta

__all__ = ["JUMP_M", "JUMP_RAD", "import_enmt482"]

JUMP_M = 0.2
"""SLAM step minus odometry step above this (m) flags a jump (TurtleBot: <= 0.4 m/s at ~6 Hz,
so honest steps disagree by a few cm)."""
JUMP_RAD = 0.2
"""Same for heading (rad)."""

DATA_COLUMNS = (
    "time_ns", "velocity_command", "rotation_command", "map_x", "map_y", "map_theta",
    "odom_x", "odom_y", "odom_theta", "beacon_id", "beacon_x", "beacon_y", "beacon_theta",
)  # fmt: skip
MAP_COLUMNS = ("id", "x", "y", "theta", "c00", "c11", "c22", "c01", "c02", "c12")


def _read(path: Path, columns) -> pd.DataFrame:
    frame = read_table(path)
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        raise ValueError(f"{path}:1: missing column(s) {', '.join(missing)}")
    for col in columns:
        values = pd.to_numeric(frame[col], errors="coerce")
        bad = values.isna() & frame[col].notna()
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"{path}:{i + 2}: {col}: not a number: {frame[col].iloc[i]!r}")
        frame[col] = values
    return frame


def _camera_cov(marker: np.ndarray, rel: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """Covariance (N, 3, 3) of ``compose(marker, inverse(rel))`` from the marker's (N, 3, 3).

    Jacobian of the composition with respect to its first pose: identity plus the
    lever arm of the rotated second pose in the heading column.
    """
    b = inverse(rel)
    c, s = np.cos(marker[:, 2]), np.sin(marker[:, 2])
    J = np.zeros((len(marker), 3, 3))
    J[:, 0, 0] = J[:, 1, 1] = J[:, 2, 2] = 1.0
    J[:, 0, 2] = -s * b[:, 0] - c * b[:, 1]
    J[:, 1, 2] = c * b[:, 0] - s * b[:, 1]
    return J @ cov @ J.transpose(0, 2, 1)


def _map_covariances(rows: pd.DataFrame) -> np.ndarray:
    """The markers' 3x3 map covariances (N, 3, 3) from ``beacon_map.csv``'s columns."""
    c = rows
    return np.stack(
        [
            np.column_stack([c["c00"], c["c01"], c["c02"]]),
            np.column_stack([c["c01"], c["c11"], c["c12"]]),
            np.column_stack([c["c02"], c["c12"], c["c22"]]),
        ],
        axis=1,
    )


def import_enmt482(src: Path) -> Log:
    """Import ``src/data.csv`` and ``src/beacon_map.csv``."""
    data_path, map_path = src / "data.csv", src / "beacon_map.csv"
    data = _read(data_path, DATA_COLUMNS)
    bmap = _read(map_path, MAP_COLUMNS).set_index("id")
    t_ns = data["time_ns"].to_numpy(dtype=np.int64)
    if (np.diff(t_ns) < 0).any():
        raise ValueError(f"{data_path}: time_ns goes backwards")

    # One row per time stamp for the streams that do not depend on the marker.
    rows = data.drop_duplicates("time_ns", keep="first").reset_index(drop=True)
    t = rows["time_ns"].to_numpy(dtype=np.int64) / 1e9
    odom = rows[["odom_x", "odom_y", "odom_theta"]].to_numpy()
    step = relative(odom[:-1], odom[1:])
    dt = np.diff(t)
    # The on-board steps are not all along the body's x axis (90th percentile: 11 deg off):
    # the chord is taken whole and turned into the arc that "exact" integration expects.
    arc_m = (
        np.sign(step[:, 0]) * np.hypot(step[:, 0], step[:, 1]) / np.sinc(step[:, 2] / (2 * np.pi))
    )
    odometry = pd.DataFrame(
        {
            "t": t[1:],
            "v": arc_m / dt,
            "omega": step[:, 2] / dt,
            "v_command": rows["velocity_command"].to_numpy()[1:],
            "omega_command": rows["rotation_command"].to_numpy()[1:],
        }
    )

    slam = rows[["map_x", "map_y", "map_theta"]].to_numpy()
    slam_step = relative(slam[:-1], slam[1:])
    off_m = np.hypot(*(slam_step[:, :2] - step[:, :2]).T)
    off_rad = np.abs(wrap_angle(slam_step[:, 2] - step[:, 2]))
    jump = np.concatenate([[False], (off_m > JUMP_M) | (off_rad > JUMP_RAD)])
    ground_truth = pd.DataFrame(
        {"t": t, "x": slam[:, 0], "y": slam[:, 1], "theta": slam[:, 2], "jump": jump.astype(int)}
    )

    seen = data.dropna(subset=["beacon_id"])
    ids = seen["beacon_id"].to_numpy(dtype=float)
    if (ids != np.round(ids)).any():
        raise ValueError(f"{data_path}: beacon_id holds a non-integer")
    ids = ids.astype(int)
    unknown = sorted(set(ids.tolist()) - set(bmap.index.tolist()))
    if unknown:
        raise ValueError(f"{map_path}: no marker {unknown} (seen in {data_path.name})")
    marker = bmap.loc[ids, ["x", "y", "theta"]].to_numpy()
    mcov = _map_covariances(bmap.loc[ids])
    rel = seen[["beacon_x", "beacon_y", "beacon_theta"]].to_numpy()
    cam = compose(marker, inverse(rel))
    ccov = _camera_cov(marker, rel, mcov)
    beacon = pd.DataFrame(
        {
            "t": seen["time_ns"].to_numpy(dtype=np.int64) / 1e9,
            "x": cam[:, 0],
            "y": cam[:, 1],
            "theta": cam[:, 2],
            "var_x": ccov[:, 0, 0],
            "var_y": ccov[:, 1, 1],
            "var_theta": ccov[:, 2, 2],
            "beacon_id": ids,
            "range": np.hypot(rel[:, 0], rel[:, 1]),
            "rel_x": rel[:, 0],
            "rel_y": rel[:, 1],
            "rel_theta": rel[:, 2],
        }
    )
    notes = [
        "odometry.csv: v, omega from successive on-board odometry poses (encoders + gyro), "
        "stamped at the end of each interval; the commands are kept as v_command, "
        "omega_command (they lead by about 0.3 s and overstate omega by about 28 %)",
        "beacon.csv: camera pose in the map from each marker sighting, "
        "marker_in_map (+) inverse(marker_in_camera); variances from the marker map "
        "covariance (first order), which explains the spread of simultaneous sightings",
        "beacon_map.csv is not ordered by id: markers looked up by id; the markers seen "
        "are in meta.toml [sensors.beacon.markers] (pose and covariance)",
        f"{len(data) - len(rows)} rows repeat a time (two markers seen): both sightings "
        "kept in beacon.csv, one row per time elsewhere",
        "camera offset from the base frame not stated in the data: zero mounting pose here, "
        "beacon_mount_stated = false (estimated from the log by calibration.mount)",
        "the marker map and the SLAM pose follow the camera's point, not the axle's: "
        "reference_point = beacon",
        f"ground_truth.csv is the RTAB-Map SLAM pose, not ground truth: {int(jump.sum())} "
        f"jumps flagged (step off the odometry's by > {JUMP_M} m or {JUMP_RAD} rad)",
    ]
    seen_ids = sorted(set(ids.tolist()))
    markers = bmap.loc[seen_ids]
    meta = {
        "sensors": {
            "beacon": {
                "mount": {"x_m": 0.0, "y_m": 0.0, "theta_rad": 0.0},
                "markers": marker_table(
                    seen_ids,
                    markers[["x", "y", "theta"]].to_numpy(),
                    _map_covariances(markers),
                ),
            }
        },
        "source": source_meta(
            "enmt482",
            [data_path, map_path],
            notes,
            name="ENMT482 TurtleBot with fiducial markers",
            citation="enmt482data",
            reference="slam",
            reference_point="beacon",
            beacon_mount_stated=False,
            reference_jumps=int(jump.sum()),
        ),
    }
    return Log(meta, {"odometry": odometry, "beacon": beacon, "ground_truth": ground_truth})
