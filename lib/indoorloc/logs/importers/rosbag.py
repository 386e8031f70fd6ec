"""ROS 1 ``.bag`` files and ROS 2 bag directories -> a log, through the ``rosbags`` package.

Which topic feeds which stream is chosen by topic name (``topics={"gyro": "/imu/data"}``;
``--topic gyro=/imu/data`` on the command line). Without a choice, ``odometry`` takes
the bag's only ``nav_msgs/Odometry`` topic and ``gyro`` its only ``sensor_msgs/Imu``
topic; pose streams (``beacon``, ``ground_truth``) are only filled when named, since a
bag's poses may be fixes, a reference or an estimator's own output.

Messages per stream:

``nav_msgs/Odometry`` -> ``odometry``
    ``v`` = twist.linear.x, ``omega`` = twist.angular.z (body frame), with their
    variances ``var_v``, ``var_omega``; as ``beacon`` / ``ground_truth``, its pose.
``sensor_msgs/Imu`` -> ``gyro``
    ``omega_z`` = the vertical component of angular_velocity, rotated into the world
    frame by the IMU's own orientation (roll and pitch are gravity-referenced, so this
    needs no tf); angular_velocity.z when the message has no orientation (covariance
    -1, REP 145). IMUs are mounted rotated: the Husky's in ``test1.bag`` shows its yaw
    on its y axis (total turn -3.60 rad rotated, -0.13 rad on z; wheels: -3.46 rad).
    The raw rates are kept as ``imu_wx``, ``imu_wy``, ``imu_wz``; ``var_omega_z`` is
    the z entry of the covariance.
``geometry_msgs/PoseStamped``, ``PoseWithCovarianceStamped`` -> ``beacon`` / ``ground_truth``
    x, y and the yaw of the orientation; variances from the covariance if there is one.

Times are the messages' header stamps (the bag's receive time when a stamp is zero).
A stream's rows are sorted by time and a repeated stamp keeps its last message; both
are counted in ``meta["source"]``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.typesys import Stores, get_typestore

from ..io import Log
from . import source_meta

__all__ = ["POSE_TYPES", "import_rosbag", "yaw_from_quaternion"]

ODOMETRY = "nav_msgs/msg/Odometry"
IMU = "sensor_msgs/msg/Imu"
POSE_TYPES = (
    ODOMETRY,
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/PoseWithCovarianceStamped",
)
ACCEPTS = {
    "odometry": (ODOMETRY,),
    "gyro": (IMU,),
    "beacon": POSE_TYPES,
    "ground_truth": POSE_TYPES,
}
DEFAULT_TYPE = {"odometry": ODOMETRY, "gyro": IMU}


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Heading (rad) of a unit quaternion: rotation about z (REP 103)."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _stamp(msg, bag_time_ns: int) -> float:
    s = msg.header.stamp
    ns = int(s.sec) * 1_000_000_000 + int(s.nanosec)
    return (ns or bag_time_ns) / 1e9


def _row(stream: str, msgtype: str, msg) -> dict:
    if stream == "odometry":
        tw, cov = msg.twist.twist, msg.twist.covariance
        return {"v": tw.linear.x, "omega": tw.angular.z, "var_v": cov[0], "var_omega": cov[35]}
    if stream == "gyro":
        w, q = msg.angular_velocity, msg.orientation
        row = {"omega_z": w.z, "var_omega_z": msg.angular_velocity_covariance[8]}
        if msg.orientation_covariance[0] != -1.0 and q.x**2 + q.y**2 + q.z**2 + q.w**2 > 0.5:
            # Vertical component of the rate: third row of R(q) (IMU frame -> world).
            row["omega_z"] = (
                2.0 * (q.x * q.z - q.w * q.y) * w.x
                + 2.0 * (q.y * q.z + q.w * q.x) * w.y
                + (1.0 - 2.0 * (q.x**2 + q.y**2)) * w.z
            )
        return {**row, "imu_wx": w.x, "imu_wy": w.y, "imu_wz": w.z}
    pose = msg.pose if msgtype.endswith("PoseStamped") else msg.pose.pose
    q = pose.orientation
    row = {"x": pose.position.x, "y": pose.position.y}
    row["theta"] = yaw_from_quaternion(q.x, q.y, q.z, q.w)
    if not msgtype.endswith("PoseStamped"):
        cov = msg.pose.covariance
        row |= {"var_x": cov[0], "var_y": cov[7], "var_theta": cov[35]}
    return row


def _choose(connections, topics: dict[str, str], path: Path) -> dict[str, tuple[str, str]]:
    """Stream -> (topic, msgtype), from the named topics and the defaults."""
    by_topic = {c.topic: c.msgtype for c in connections}
    listing = ", ".join(f"{t} ({m})" for t, m in sorted(by_topic.items()))
    chosen = {}
    for stream, topic in topics.items():
        if stream not in ACCEPTS:
            raise ValueError(f"no stream {stream!r} from a bag; choose from {', '.join(ACCEPTS)}")
        if topic not in by_topic:
            raise ValueError(f"{path}: no topic {topic!r}; the bag has {listing}")
        if by_topic[topic] not in ACCEPTS[stream]:
            raise ValueError(
                f"{path}: topic {topic} is {by_topic[topic]}; {stream} takes "
                f"{' or '.join(ACCEPTS[stream])}"
            )
        chosen[stream] = (topic, by_topic[topic])
    for stream, msgtype in DEFAULT_TYPE.items():
        if stream in chosen:
            continue
        candidates = sorted(t for t, m in by_topic.items() if m == msgtype)
        if len(candidates) > 1:
            raise ValueError(
                f"{path}: several {msgtype} topics ({', '.join(candidates)}): "
                f"name one with {stream}=TOPIC"
            )
        if candidates:
            chosen[stream] = (candidates[0], msgtype)
    if "odometry" not in chosen:
        raise ValueError(f"{path}: no {ODOMETRY} topic for odometry; the bag has {listing}")
    return chosen


def _read(path: Path, topics: dict[str, str]):
    """Rows per chosen stream, and the choice (stream -> (topic, msgtype))."""
    # ROS 2 bags may carry no message definitions; Humble's standard types fill in.
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        chosen = _choose(reader.connections, dict(topics), path)
        rows: dict[str, list[dict]] = {s: [] for s in chosen}
        for stream, (topic, msgtype) in chosen.items():
            conns = [c for c in reader.connections if c.topic == topic]
            for conn, bag_ns, raw in reader.messages(connections=conns):
                msg = reader.deserialize(raw, conn.msgtype)
                rows[stream].append({"t": _stamp(msg, bag_ns), **_row(stream, msgtype, msg)})
    return rows, chosen


def import_rosbag(src: Path, bag: str | None = None, topics: dict[str, str] | None = None) -> Log:
    """Import a ROS 1 ``.bag`` file or a ROS 2 bag directory.

    ``src`` is the bag, or a directory holding it when ``bag`` names the file.
    """
    path = src / bag if bag else src
    if not path.exists():
        raise FileNotFoundError(f"{path}: not found")
    try:
        rows, chosen = _read(path, topics or {})
    except AnyReaderError as exc:
        raise ValueError(f"{path}: not a readable ROS bag ({exc})") from None
    is_ros1 = path.is_file()
    streams, notes = {}, []
    counts = {}
    for stream, records in rows.items():
        topic = chosen[stream][0]
        if not records:
            raise ValueError(f"{path}: topic {topic} has no messages")
        frame = pd.DataFrame(records)
        t = frame["t"].to_numpy()
        out_of_order = int((np.diff(t) < 0).sum())
        frame = frame.sort_values("t", kind="stable")
        deduped = frame.drop_duplicates("t", keep="last").reset_index(drop=True)
        repeated = len(frame) - len(deduped)
        streams[stream] = deduped
        counts[stream] = {
            "topic": topic,
            "messages": len(records),
            "out_of_order": out_of_order,
            "repeated_stamps_removed": repeated,
        }
        notes.append(
            f"{stream}.csv from {topic} ({chosen[stream][1]}): {len(records)} messages, "
            f"{out_of_order} out of order (sorted), {repeated} repeated stamps removed"
        )
    if "gyro" in streams:
        notes.append(
            "gyro.csv omega_z: vertical component of the IMU rate, rotated by the IMU's "
            "own orientation (raw axes kept as imu_wx, imu_wy, imu_wz)"
        )
    notes.append("sensor mounting poses not read from the bag's tf: zero offsets assumed")
    sensors = {
        s: {"mount": {"x_m": 0.0, "y_m": 0.0, "theta_rad": 0.0}}
        for s in ("gyro", "beacon")
        if s in streams
    }
    files = [path] if is_ros1 else sorted(p for p in path.iterdir() if p.is_file())
    meta = {
        "sensors": sensors,
        "source": source_meta(
            "rosbag",
            files,
            notes,
            name=path.name,
            ros_version=1 if is_ros1 else 2,
            topics=counts,
        ),
    }
    if not sensors:
        del meta["sensors"]
    return Log(meta, streams)
