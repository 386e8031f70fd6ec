"""Importers and datasets: exact round trips on made-up files, facts of the real logs.

The real-log tests need the files (``INDOORLOC_DATA_DIR``, or the download cache) and
skip cleanly without them; with them they check counts and physics the README states.
"""

from __future__ import annotations

import math
import os
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from indoorloc import datasets
from indoorloc.cli.main import main
from indoorloc.estimators.odometry import integrate
from indoorloc.geometry import compose, inverse, wrap_angle
from indoorloc.logs import read_log, write_log
from indoorloc.logs.importers import run_importer
from indoorloc.logs.importers.rosbag import yaw_from_quaternion


def needs(log_name: str):
    return pytest.mark.skipif(
        not datasets.available(log_name),
        reason=f"{log_name}: set INDOORLOC_DATA_DIR (or fetch it once) to run",
    )


# --------------------------------------------------------------------------- datasets


def test_every_dataset_file_has_a_pinned_origin_and_a_sha256():
    for ds in datasets.DATASETS.values():
        for f in ds.files:
            urls = [f.url] if f.url else [u for u, _, _ in f.parts]
            assert urls and all(u.startswith(datasets.RAW + "/") for u in urls)
            # pinned: a 40-hex commit in every URL
            assert all(len(u.split("/")[5]) == 40 for u in urls), urls
            assert len(f.sha256) == 64 and int(f.sha256, 16) >= 0
    assert set(datasets.LOGS) == {
        "mrclam-ds4-robot3", "enmt482", "rl-test1", "rl-test2", "ucsd-20", "ucsd-21", "ucsd-23",
    }  # fmt: skip


def test_join_parts_drops_the_second_halfs_header(tmp_path):
    a, b = tmp_path / "a.dat", tmp_path / "b.dat"
    a.write_bytes(b"# h1\n# h2\n1 2\n3 4\n")
    b.write_bytes(b"# h1\n# h2\n# h3\n# h4\n5 6\n7 8\n")
    out = datasets.join_parts([(a, 0), (b, 4)], tmp_path / "ab.dat")
    assert out.read_bytes() == b"# h1\n# h2\n1 2\n3 4\n5 6\n7 8\n"


def test_local_copy_with_a_wrong_sha256_is_refused(tmp_path, monkeypatch):
    d = tmp_path / "mrclam_dataset4_robot3"
    d.mkdir()
    (d / "Barcodes.dat").write_text("  1 5\n")
    monkeypatch.setenv(datasets.DATA_DIR_ENV, str(tmp_path))
    with pytest.raises(ValueError, match=r"sha256 \w+ does not match the pinned 23d73abd"):
        datasets.fetch_file("mrclam_dataset4_robot3", "Barcodes.dat")
    with pytest.raises(FileNotFoundError, match=r"Robot3_Odometry\.dat: not found"):
        datasets.fetch_file("mrclam_dataset4_robot3", "Robot3_Odometry.dat")
    assert not datasets.available("mrclam-ds4-robot3")


def test_offline_download_is_a_clean_error(tmp_path, monkeypatch):
    def offline(url, **_):
        raise ConnectionError("Name or service not known")

    monkeypatch.setattr(datasets.pooch, "retrieve", offline)
    monkeypatch.delenv(datasets.DATA_DIR_ENV, raising=False)
    monkeypatch.setenv(datasets.CACHE_DIR_ENV, str(tmp_path))
    with pytest.raises(FileNotFoundError, match=r"Barcodes\.dat: download failed .* INDOORLOC"):
        datasets.fetch_file("mrclam_dataset4_robot3", "Barcodes.dat")


@needs("mrclam-ds4-robot3")
def test_download_path_joins_the_vicon_halves_to_the_pinned_file(tmp_path, monkeypatch):
    """Without a local copy the files come through pooch; the two Vicon halves, joined as
    the README says, must give the pinned Robot3_Groundtruth.dat."""
    whole = datasets.fetch_file("mrclam_dataset4_robot3", "Robot3_Groundtruth.dat")
    lines = whole.read_bytes().splitlines(keepends=True)
    halves = {"training": lines[:40000], "validation": lines[:4] + lines[40000:]}
    originals = {"Barcodes.dat": datasets.fetch_file("mrclam_dataset4_robot3", "Barcodes.dat")}
    served = {}

    def retrieve(url, known_hash, path, fname=None):
        served[url] = known_hash
        out = Path(path) / (fname or url.rsplit("/", 1)[-1])
        out.parent.mkdir(parents=True, exist_ok=True)
        half = next((k for k in halves if k in url), None)
        if half:  # made-up halves: their pinned hashes are the upstream files'
            out.write_bytes(b"".join(halves[half]))
        else:
            shutil.copy(originals[fname], out)
        return str(out)

    monkeypatch.setattr(datasets.pooch, "retrieve", retrieve)
    local = os.environ.pop(datasets.DATA_DIR_ENV, None)
    try:
        monkeypatch.setenv(datasets.CACHE_DIR_ENV, str(tmp_path))
        joined = datasets.fetch_file("mrclam_dataset4_robot3", "Robot3_Groundtruth.dat")
        assert datasets.sha256(joined) == datasets.sha256(whole)
        assert joined.parent == tmp_path / "raw" / "mrclam_dataset4_robot3"
        barcodes = datasets.fetch_file("mrclam_dataset4_robot3", "Barcodes.dat")
    finally:
        if local is not None:
            os.environ[datasets.DATA_DIR_ENV] = local
    assert barcodes.read_bytes().startswith(b"# UTIAS")
    assert sorted(served.values()) == sorted(
        f"sha256:{h}"
        for h in (
            "ca79af5f51ae7d3a9fc5a144262f3ba6ce62fb5377cfbde5a9cf010a8363c135",
            "aa9f75ffd5e124ba966a87f3a25d79e0c5157677c73bf8d769dee204e0a73d40",
            "23d73abd72dc5ecef506ffe68b6bf7fb01582441e6dcb0f291a6fc9aaafe423b",
        )
    )
    assert all("/9b930174d8fa2085b04fdecde934a411cb1e3ad2/" in u for u in served if "ds0" in u)


@needs("mrclam-ds4-robot3")
def test_real_files_match_their_sha256():
    for f in datasets.DATASETS["mrclam_dataset4_robot3"].files:
        assert datasets.sha256(datasets.fetch_file("mrclam_dataset4_robot3", f.name)) == f.sha256


@needs("ucsd-20")
def test_imported_log_is_cached_and_valid(tmp_path, monkeypatch):
    monkeypatch.setenv(datasets.CACHE_DIR_ENV, str(tmp_path))
    first = datasets.imported_log("ucsd-20")
    stamp = (first / ".complete").stat().st_mtime_ns
    again = datasets.imported_log("ucsd-20")
    assert again == first and (again / ".complete").stat().st_mtime_ns == stamp
    log = datasets.load_log("ucsd-20")
    assert log.meta["source"]["dataset"] == "ucsd_ece276a_encoders_imu"
    assert len(log.wheels) == 4956 and len(log.gyro) == 12187


# --------------------------------------------------------------------------- MRCLAM


@pytest.fixture(scope="module")
def mrclam():
    if not datasets.available("mrclam-ds4-robot3"):
        pytest.skip("MRCLAM data not available")
    return run_importer("mrclam", datasets.fetch("mrclam_dataset4_robot3"), robot=3)


def test_mrclam_counts(mrclam):
    src = mrclam.meta["source"]
    assert src["sightings_total"] == 7720
    assert src["sightings_of_robots_removed"] == 1277
    assert src["sightings_unknown_barcode_removed"] == 0
    assert len(mrclam.landmark_obs) == 7720 - 1277
    assert len(mrclam.landmarks) == 15
    assert sorted(mrclam.landmarks.landmark_id) == list(range(6, 21))
    assert not set(mrclam.landmark_obs.landmark_id) & set(range(1, 6))
    assert len(mrclam.odometry) == 95819 - 8  # 8 repeated time stamps
    assert len(mrclam.ground_truth) == 87676
    assert src["odometry_is_commands"] is True


def test_mrclam_barcodes_map_to_the_right_landmarks(mrclam):
    """Ranges predicted from Vicon and the map agree with the measured ones (~7 cm)."""
    gt, obs = mrclam.ground_truth, mrclam.landmark_obs
    lm = mrclam.landmarks.set_index("landmark_id").loc[obs.landmark_id, ["x", "y"]].to_numpy()
    t = obs.t.to_numpy()
    x, y = np.interp(t, gt.t, gt.x), np.interp(t, gt.t, gt.y)
    th = np.interp(t, gt.t, np.unwrap(gt.theta))
    range_err = np.abs(np.hypot(lm[:, 0] - x, lm[:, 1] - y) - obs.range)
    bearing_err = np.abs(wrap_angle(np.arctan2(lm[:, 1] - y, lm[:, 0] - x) - th - obs.bearing))
    # Reading the barcode as a subject number gives a 0.40 m median error instead.
    assert np.median(range_err) < 0.08
    assert np.median(bearing_err) < 0.015


def test_mrclam_log_round_trips_through_the_checks(mrclam, tmp_path):
    back = read_log(write_log(mrclam, tmp_path / "m"))
    assert np.array_equal(back.landmark_obs.landmark_id, mrclam.landmark_obs.landmark_id)
    assert np.abs(back.ground_truth.t - mrclam.ground_truth.t).max() < 1e-6


def test_mrclam_drops_other_robots_on_a_tiny_dataset(tmp_path):
    hdr = "# header\n"
    (tmp_path / "Barcodes.dat").write_text(hdr + "1 5\n2 14\n6 45\n7 90\n")
    (tmp_path / "Landmark_Groundtruth.dat").write_text(hdr + "6 1 2 0 0\n7 3 4 0 0\n")
    (tmp_path / "Robot1_Odometry.dat").write_text(hdr + "0 0 0\n0.5 0.1 0\n0.5 0.2 0\n1 0 0\n")
    (tmp_path / "Robot1_Groundtruth.dat").write_text(hdr + "0 0 0 0\n1 0.1 0 0\n")
    (tmp_path / "Robot1_Measurement.dat").write_text(
        hdr + "0.1 45 1.0 0.1\n0.2 14 2.0 0.2\n0.2 90 3.0 0.3\n0.3 99 4.0 0.4\n"
    )
    log = run_importer("mrclam", tmp_path, robot=1)
    assert log.landmark_obs.landmark_id.tolist() == [6, 7]
    assert log.landmark_obs.range.tolist() == [1.0, 3.0]
    assert log.meta["source"]["sightings_of_robots_removed"] == 1
    assert log.meta["source"]["sightings_unknown_barcode_removed"] == 1
    assert log.odometry.v.tolist() == [0.0, 0.2, 0.0]  # last command at a repeated time


# --------------------------------------------------------------------------- ENMT482


@pytest.fixture(scope="module")
def enmt():
    if not datasets.available("enmt482"):
        pytest.skip("ENMT482 data not available")
    return run_importer("enmt482", datasets.fetch("enmt482_turtlebot_beacons"))


def test_enmt482_counts_and_fix_accuracy(enmt):
    assert len(enmt.beacon) == 1137  # every sighting, both of a two-marker time kept
    assert len(enmt.ground_truth) == 3723 - 212
    assert len(enmt.odometry) == len(enmt.ground_truth) - 1
    g, b = enmt.ground_truth, enmt.beacon
    err = np.hypot(b.x - np.interp(b.t, g.t, g.x), b.y - np.interp(b.t, g.t, g.y))
    dth = wrap_angle(b.theta - np.interp(b.t, g.t, np.unwrap(g.theta)))
    # One sighting gives the camera pose to ~7 cm / 0.02 rad of the SLAM pose (median).
    assert np.median(err) < 0.08
    assert np.median(np.abs(dth)) < 0.03
    assert enmt.meta["sensors"]["beacon"]["mount"] == {"x_m": 0.0, "y_m": 0.0, "theta_rad": 0.0}


def test_enmt482_fix_variances_explain_simultaneous_sightings(enmt):
    """Two markers seen at one instant give two fixes of one pose: their difference tests
    the variances without trusting the SLAM reference."""
    two = enmt.beacon[enmt.beacon.t.duplicated(keep=False)]
    a, b = two.iloc[0::2].reset_index(drop=True), two.iloc[1::2].reset_index(drop=True)
    assert len(a) == 212 and (a.t == b.t).all()
    for col in ("x", "y", "theta"):
        d = (a[col] - b[col]).to_numpy()
        d = wrap_angle(d) if col == "theta" else d
        ratio = np.mean(d**2 / (a[f"var_{col}"] + b[f"var_{col}"]).to_numpy())
        assert 0.7 < ratio < 1.15, (col, ratio)  # measured 0.85, 1.04, 0.78


def test_enmt482_flags_the_slam_jumps(enmt):
    g = enmt.ground_truth
    jumps = g.t[g.jump == 1].to_numpy() - g.t.iloc[0]
    step = np.hypot(np.diff(g.x), np.diff(g.y))
    # The biggest SLAM step (about 19 m, README: up to 23 m between 274 s and 403 s) is flagged.
    big = int(np.argmax(step)) + 1
    assert step.max() > 15 and g.jump.iloc[big] == 1
    assert ((jumps > 274) & (jumps < 403)).sum() >= 10
    assert g.jump.sum() == enmt.meta["source"]["reference_jumps"] == 14


def test_enmt482_odometry_speeds_rebuild_the_onboard_path(enmt):
    data = pd.read_csv(datasets.fetch_file("enmt482_turtlebot_beacons", "data.csv"))
    odom = data.drop_duplicates("time_ns")[["odom_x", "odom_y", "odom_theta"]].to_numpy()
    dt = np.diff(enmt.ground_truth.t.to_numpy())
    path = integrate(enmt.odometry.v * dt, enmt.odometry.omega * dt, odom[0], method="exact")
    # Headings are rebuilt exactly; positions to 0.6 m over a 100 m drive (0.54 m
    # measured), because some on-board steps move sideways, which a unicycle cannot.
    assert np.abs(wrap_angle(path[:, 2] - odom[:, 2])).max() < 1e-6
    assert np.hypot(*(path[:, :2] - odom[:, :2]).T).max() < 0.6
    travelled = np.abs(enmt.odometry.v * dt).sum()
    assert abs(travelled / np.hypot(*np.diff(odom[:, :2], axis=0).T).sum() - 1) < 0.002


def _enmt_files(tmp_path, order):
    marker = {0: (2.0, 1.0, math.pi), 1: (-1.0, 3.0, -math.pi / 2)}
    cov = "0.01,0,0,0,0.01,0,0,0,0.001"
    (tmp_path / "beacon_map.csv").write_text(
        "id,x,y,theta,c00,c01,c02,c10,c11,c12,c20,c21,c22\n"
        + "".join(f"{i},{marker[i][0]},{marker[i][1]},{marker[i][2]},{cov}\n" for i in order)
    )
    cam = np.array([0.5, 0.2, 0.3])
    rel = {i: compose(inverse(cam), np.array(marker[i])).tolist() for i in marker}
    rows = ["time_ns,velocity_command,rotation_command,map_x,map_y,map_theta,"
            "odom_x,odom_y,odom_theta,beacon_id,beacon_x,beacon_y,beacon_theta"]  # fmt: skip
    pose = "0.5,0.2,0.3,0.5,0.2,0.3"
    for t, i in ((1_000_000_000, 0), (1_000_000_000, 1), (1_100_000_000, None)):
        b = ",,," if i is None else f"{i},{rel[i][0]!r},{rel[i][1]!r},{rel[i][2]!r}"
        rows.append(f"{t},0.1,0.0,{pose},{b}")
    (tmp_path / "data.csv").write_text("\n".join(rows) + "\n")
    return cam


@pytest.mark.parametrize("order", [(0, 1), (1, 0)])
def test_enmt482_fix_is_the_camera_pose_whatever_the_map_order(tmp_path, order):
    cam = _enmt_files(tmp_path, order)
    log = run_importer("enmt482", tmp_path)
    fixes = log.beacon[["x", "y", "theta"]].to_numpy()
    assert log.beacon.beacon_id.tolist() == [0, 1]
    assert np.abs(fixes - cam).max() < 1e-12
    assert len(log.ground_truth) == 2 and abs(log.odometry.v.iloc[0]) < 1e-12


# --------------------------------------------------------------------------- UCSD


def test_ucsd_sides_are_the_mean_of_front_and_rear(tmp_path):
    counts = np.array([[1, 2, 3], [4, 5, 6], [7, 8, 9], [10, 11, 12]], dtype=np.int16)
    np.savez(tmp_path / "Encoders7.npz", counts=counts, time_stamps=np.array([0.0, 0.025, 0.05]))
    w = np.zeros((3, 4))
    w[2] = [0.1, 0.2, 0.3, 0.4]
    np.savez(tmp_path / "Imu7.npz", angular_velocity=w, time_stamps=np.arange(4) * 0.01)
    log = run_importer("ucsd", tmp_path, run=7)
    fl_rl_m = (4 + 5 + 6 + 10 + 11 + 12) / 2 * math.pi * 0.254 / 360
    assert abs(log.wheels.ticks_left.iloc[-1] * log.robot.metres_per_tick - fl_rl_m) < 1e-15
    assert log.wheels.ticks_right.tolist() == [8, 18, 30]  # FR + RR, cumulative
    assert log.gyro.omega_z.tolist() == [0.1, 0.2, 0.3, 0.4]
    with pytest.raises(FileNotFoundError, match=r"Encoders8\.npz"):
        run_importer("ucsd", tmp_path, run=8)
    whole = (tmp_path / "Imu7.npz").read_bytes()
    for junk in (whole[: len(whole) // 2], b"not numpy", b""):
        (tmp_path / "Imu7.npz").write_bytes(junk)
        with pytest.raises(ValueError, match=r"Imu7\.npz: not a readable \.npz archive"):
            run_importer("ucsd", tmp_path, run=7)


@needs("ucsd-23")
def test_ucsd_real_run_counts():
    log = run_importer("ucsd", datasets.fetch("ucsd_ece276a_encoders_imu"), run=23)
    assert len(log.wheels) == 3809 and len(log.gyro) == 9416
    # Run 23 in total: left 32576 + 32574, right 33707 + 33789 ticks.
    assert log.wheels.ticks_left.iloc[-1] == 32576 + 32574
    assert log.wheels.ticks_right.iloc[-1] == 33707 + 33789


# --------------------------------------------------------------------------- ROS bags


def test_yaw_from_quaternion():
    for yaw in np.linspace(-3.1, 3.1, 13):
        assert abs(yaw_from_quaternion(0, 0, math.sin(yaw / 2), math.cos(yaw / 2)) - yaw) < 1e-12


def _write_bag(path, ros: int, tilted_imu: bool = False, mcap: bool = False):
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC if ros == 1 else Stores.ROS2_HUMBLE)
    T = ts.types
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    Vec, Quat = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
    Point, Pose = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Pose"]
    PwC, Twist = T["geometry_msgs/msg/PoseWithCovariance"], T["geometry_msgs/msg/Twist"]
    TwC = T["geometry_msgs/msg/TwistWithCovariance"]

    def header(k):
        seq = {"seq": k} if ros == 1 else {}  # ROS 1 headers carry a sequence number
        return Header(**seq, stamp=Time(sec=100 + k, nanosec=500_000_000), frame_id="odom")

    cov = np.zeros(36)
    cov[0], cov[7], cov[35] = 0.04, 0.09, 0.01
    msgs = []
    for k in range(3):
        q = Quat(x=0.0, y=0.0, z=math.sin(0.1 * k), w=math.cos(0.1 * k))
        pose = Pose(position=Point(x=1.0 * k, y=2.0, z=0.0), orientation=q)
        twist = Twist(linear=Vec(x=0.5 * k, y=0.0, z=0.0), angular=Vec(x=0.0, y=0.0, z=-0.1 * k))
        odo = T["nav_msgs/msg/Odometry"](
            header=header(k), child_frame_id="base", pose=PwC(pose=pose, covariance=cov),
            twist=TwC(twist=twist, covariance=cov),
        )  # fmt: skip
        # A tilted IMU (turned 90 deg about x) sees the yaw rate on its y axis.
        h = math.sqrt(0.5)
        if tilted_imu:
            imu_q, rate = Quat(x=h, y=0.0, z=0.0, w=h), Vec(x=0.0, y=0.3 * k, z=0.0)
        else:
            imu_q, rate = q, Vec(x=0.0, y=0.0, z=0.3 * k)
        imu = T["sensor_msgs/msg/Imu"](
            header=header(k), orientation=imu_q, orientation_covariance=np.zeros(9),
            angular_velocity=rate,
            angular_velocity_covariance=np.full(9, 0.002),
            linear_acceleration=Vec(x=0.0, y=0.0, z=9.8),
            linear_acceleration_covariance=np.zeros(9),
        )  # fmt: skip
        fix = T["geometry_msgs/msg/PoseWithCovarianceStamped"](
            header=header(k), pose=PwC(pose=pose, covariance=cov)
        )
        msgs += [("/odom", odo), ("/imu", imu), ("/fix", fix)]
    if ros == 1:
        from rosbags.rosbag1 import Writer

        writer, ser = Writer(path), ts.serialize_ros1
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        plugin = StoragePlugin.MCAP if mcap else StoragePlugin.SQLITE3
        writer, ser = Writer(path, version=9, storage_plugin=plugin), ts.serialize_cdr
    with writer:
        conns = {
            topic: writer.add_connection(topic, type(m).__msgtype__, typestore=ts)
            for topic, m in msgs[:3]
        }
        for k, (topic, m) in enumerate(msgs):
            writer.write(conns[topic], (100 + k // 3) * 1_000_000_000, ser(m, type(m).__msgtype__))


@pytest.mark.parametrize(
    ("ros", "tilted_imu", "mcap"),
    [(1, False, False), (2, False, False), (2, False, True), (1, True, False)],
)
def test_rosbag_round_trip(tmp_path, ros, tilted_imu, mcap):
    bag = tmp_path / ("b.bag" if ros == 1 else "b2")
    _write_bag(bag, ros, tilted_imu, mcap)
    log = run_importer("rosbag", bag, topics={"beacon": "/fix"})
    t = [100.5, 101.5, 102.5]
    assert log.odometry.t.tolist() == t and log.gyro.t.tolist() == t
    assert log.odometry.v.tolist() == [0.0, 0.5, 1.0]
    assert np.allclose(log.odometry.omega, [0.0, -0.1, -0.2], atol=1e-15)
    assert np.allclose(log.gyro.omega_z, [0.0, 0.3, 0.6], atol=1e-15)
    assert np.allclose(log.beacon.theta, [0.0, 0.2, 0.4], atol=1e-12)
    assert log.beacon.var_y.tolist() == [0.09] * 3 and log.gyro.var_omega_z.tolist() == [0.002] * 3
    assert log.meta["source"]["ros_version"] == ros
    with pytest.raises(ValueError, match="topic /imu is sensor_msgs/msg/Imu; beacon takes"):
        run_importer("rosbag", bag, topics={"beacon": "/imu"})
    with pytest.raises(ValueError, match="no topic '/nope'; the bag has /fix"):
        run_importer("rosbag", bag, topics={"gyro": "/nope"})
    if ros == 1:
        cut = tmp_path / "cut.bag"
        cut.write_bytes(bag.read_bytes()[:3000])
        with pytest.raises(ValueError, match=r"cut\.bag: not a readable ROS bag"):
            run_importer("rosbag", cut)


@needs("rl-test1")
def test_rosbag_real_husky_imu_is_mounted_rotated():
    """test1's IMU shows the yaw on its y axis; rotated by its own orientation, its turn
    agrees with the wheels' to 4 % (-3.60 vs -3.46 rad), where its raw z gives -0.13."""
    src = datasets.fetch("robot_localization_bags", ("test1.bag",))
    log = run_importer("rosbag", src, bag="test1.bag")
    g, o = log.gyro, log.odometry
    turn_gyro = np.sum(g.omega_z.to_numpy()[:-1] * np.diff(g.t))
    turn_raw_z = np.sum(g.imu_wz.to_numpy()[:-1] * np.diff(g.t))
    turn_wheels = np.sum(o.omega.to_numpy()[:-1] * np.diff(o.t))
    assert abs(turn_gyro / turn_wheels - 1) < 0.05
    assert abs(turn_raw_z) < 0.2
    assert np.corrcoef(g.omega_z, np.interp(g.t, o.t, o.omega))[0, 1] > 0.8


@needs("rl-test2")
def test_rosbag_real_jackal_bag():
    src = datasets.fetch("robot_localization_bags", ("test2.bag",))
    log = run_importer("rosbag", src, bag="test2.bag")
    assert len(log.odometry) == 3060 and len(log.gyro) == 3061
    assert abs(log.gyro.t.iloc[-1] - log.gyro.t.iloc[0] - 61.2) < 0.1  # a 61 s bag at 50 Hz


# --------------------------------------------------------------------------- CSV + CLI


def test_csv_units_convert_exactly(tmp_path):
    src = tmp_path / "robot.csv"
    src.write_text("stamp_ns,speed,turn\n1000000000,250,90\n1500000000,-250,-180\n")
    log = run_importer(
        "csv", src, stream="odometry", columns={"t": "stamp_ns", "v": "speed", "omega": "turn"},
        units={"t": "ns", "v": "mm/s", "omega": "deg/s"},
    )  # fmt: skip
    assert log.odometry.t.tolist() == [1.0, 1.5]
    assert log.odometry.v.tolist() == [0.25, -0.25]
    assert np.allclose(log.odometry.omega, [math.pi / 2, -math.pi], rtol=1e-15)
    with pytest.raises(ValueError, match="v is in m/s; 'deg' converts to rad"):
        run_importer("csv", src, stream="odometry", columns={"v": "speed"}, units={"v": "deg"})
    with pytest.raises(ValueError, match=r"robot.csv:1: no source column for omega=yaw"):
        run_importer("csv", src, stream="odometry", columns={"omega": "yaw"})
    with pytest.raises(ValueError, match="odometry has no column 'speed'"):
        run_importer("csv", src, stream="odometry", columns={"speed": "speed"})


def test_cli_import_then_add_then_validate(tmp_path, capsys):
    a, g = tmp_path / "a.csv", tmp_path / "g.csv"
    a.write_text("ms,v\n0,0.1\n100,0.1\n200,0.0\n")
    g.write_text("ms;w\n0;1.0\n50;2.0\n")
    out = str(tmp_path / "log")
    base = ["import", "csv", "--out", out]
    odo = [*base, str(a), "--stream", "odometry", "--column", "t=ms", "--unit", "t=ms",
           "--column", "v=v", "--column", "omega=v"]  # fmt: skip
    assert main(odo) == 0
    assert main(odo) == 2 and "already holds a log" in capsys.readouterr().err
    gyro = [*base, str(g), "--add", "--stream", "gyro", "--column", "t=ms", "--unit", "t=ms",
            "--column", "omega_z=w", "--unit", "omega_z=deg/s", "--delimiter", ";"]  # fmt: skip
    assert main(gyro) == 0
    assert main(["validate", out]) == 0
    log = read_log(out)
    assert log.gyro.t.tolist() == [0.0, 0.05]
    assert np.allclose(log.gyro.omega_z, np.radians([1.0, 2.0]), rtol=1e-15)
    assert len(log.meta["source"]["notes"]) == 2


def test_cli_import_errors_are_one_line(tmp_path, capsys):
    assert main(["import", "mrclam", str(tmp_path), "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Robot3_Odometry.dat: not found" in err
    assert "Traceback" not in err


@needs("mrclam-ds4-robot3")
def test_cli_imports_the_real_mrclam(tmp_path, capsys):
    src = datasets.fetch("mrclam_dataset4_robot3")
    shutil.copytree(src, tmp_path / "src")
    assert main(["import", "mrclam", str(tmp_path / "src"), "--out", str(tmp_path / "m")]) == 0
    assert "landmark_obs 6443, landmarks 15" in capsys.readouterr().out


# --------------------------------------------------------------------------- experiment


@needs("mrclam-ds4-robot3")
def test_real_logs_summary_dead_reckoning_on_mrclam(tmp_path, monkeypatch):
    from indoorloc import experiments

    monkeypatch.setenv(datasets.CACHE_DIR_ENV, str(tmp_path))
    result = experiments.run("real-logs-summary", quick=True)
    summary = result["logs"]["mrclam-ds4-robot3"]
    assert summary["rows"]["landmarks"] == 15
    assert summary["sightings_of_robots_removed"] == 1277
    assert summary["citation"] == "leung2011mrclam"
    dr = result["dead_reckoning"]["mrclam-ds4-robot3"]
    # The issue quotes about 4.7 m for dead reckoning on this log; the raw Vicon path is
    # 79.7 m (README: jitter included).
    assert 4.5 < dr["ate_rmse_m"] < 5.0
    assert abs(dr["distance_m"] - 79.7) < 0.1
    assert dr["nees_mean"] is None  # plain odometry keeps no covariance
    # the preparation estimates the commands' lead and overstatement from the sightings
    # alone (README, against Vicon: about 0.17 s, true/commanded 0.89 for v and 0.81 for
    # omega; the sightings see less of v's, and ekf_scale learns the rest in the run)
    cmd = result["prepared"]["mrclam-ds4-robot3"]
    assert 0.1 < cmd["delay_s"] < 0.3
    assert 0.8 < cmd["v_scale"] < 1.0 and 0.7 < cmd["omega_scale"] < 0.95


def test_gyro_vs_wheels_recovers_a_skid_steer_scale_and_bias():
    """Gyro = 0.5 x the wheels' yaw rate + 0.01 rad/s: scale 0.5, track twice the nominal."""
    from indoorloc.experiments.real_logs import gyro_vs_wheels
    from indoorloc.logs import Log

    rng = np.random.default_rng(4)
    n = 400
    t = np.arange(n) * 0.025
    d_right = np.where(np.arange(n) < 100, 0, rng.integers(-20, 21, n))  # first 2.5 s still
    d_left = np.where(np.arange(n) < 100, 0, rng.integers(-20, 21, n))
    robot = {"wheel_diameter_m": 0.254, "wheelbase_m": 0.4, "encoder_ticks_per_rev": 720}
    log = Log({"robot": robot}, {"wheels": pd.DataFrame(
        {"t": t, "ticks_left": np.cumsum(d_left), "ticks_right": np.cumsum(d_right)}
    )})  # fmt: skip
    m = log.robot.metres_per_tick
    rate = (np.diff(d_right.cumsum()) - np.diff(d_left.cumsum())) * m / 0.4 / 0.025
    tg = t[1:] - 0.0125  # gyro sampled at the middle of each wheel interval
    log.streams["gyro"] = pd.DataFrame({"t": tg, "omega_z": 0.5 * rate + 0.01})
    out = gyro_vs_wheels(log)
    assert abs(out["scale"] - 0.5) < 1e-9 and abs(out["effective_wheelbase_m"] - 0.8) < 1e-8
    assert abs(out["gyro_bias_rad_s"] - 0.01) < 1e-12 and out["stationary_rows"] == 99


@settings(max_examples=int(os.environ.get("FUZZ_N", 50)), deadline=None)
@given(
    junk=st.one_of(
        st.binary(max_size=300),
        st.lists(st.text(alphabet='0123456789.,-"ab\n ', max_size=40), max_size=6).map("\n".join),
    ),
    fmt=st.sampled_from(["csv", "enmt482", "mrclam", "ucsd"]),
)
def test_importers_fail_cleanly_on_junk(junk, fmt):
    """Whatever the source holds, an importer returns a log or raises ValueError (which the
    CLI prints as one line), never anything else."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        data = junk if isinstance(junk, bytes) else junk.encode()
        target = {"csv": "x.csv", "enmt482": "data.csv", "mrclam": "Barcodes.dat",
                  "ucsd": "Encoders1.npz"}[fmt]  # fmt: skip
        (d / target).write_bytes(data)
        if fmt == "enmt482":
            (d / "beacon_map.csv").write_text("id,x,y,theta,c00,c01,c02,c10,c11,c12,c20,c21,c22\n")
        if fmt == "mrclam":
            for f in ("Robot1_Odometry", "Robot1_Measurement", "Robot1_Groundtruth"):
                (d / f"{f}.dat").write_text("# h\n0 0 0 0\n")
            (d / "Landmark_Groundtruth.dat").write_text("6 1 2 0 0\n")
        if fmt == "ucsd":
            np.savez(d / "Imu1.npz", angular_velocity=np.zeros((3, 2)), time_stamps=[0.0, 1.0])
        options = {
            "csv": {"stream": "gyro", "columns": {"t": "a", "omega_z": "b"}},
            "mrclam": {"robot": 1},
            "ucsd": {"run": 1},
        }.get(fmt, {})
        src = d / "x.csv" if fmt == "csv" else d
        try:
            run_importer(fmt, src, **options)
        except ValueError as exc:
            assert str(exc) and "\n" not in str(exc).strip()
