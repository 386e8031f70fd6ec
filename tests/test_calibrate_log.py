"""``indoorloc calibrate``: a log's calibration from its own data, against what the
simulator knows (its true robot, the gyro unit it drew)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from indoorloc.calibration.from_log import calibrate_log, still_stops
from indoorloc.evaluation import evaluate
from indoorloc.experiments.fusion_thesis import THESIS_TABLE3_PCT, calibrated
from indoorloc.fusion import localize
from indoorloc.fusion.odometry import Calibration
from indoorloc.logs import Log, read_log, write_log
from indoorloc.sensors.gyro import GyroParams
from indoorloc.simulation import make_simulator
from indoorloc.simulation.scenarios import (
    LAB_ROBOT_TRUE,
    Scenario,
    Waypoint,
    get_scenario,
    run_scenario,
)
from indoorloc.simulation.sensors_rig import RigConfig

GYRO_SCALE = 1.02
SEED = 3


def _shuttle() -> Scenario:
    """Back and forth over 1 m near the projector, a half turn at each end, alternately
    left and right (so that the wheels' turn and travel separate), 3 s stops."""
    legs = []
    for i in range(6):
        side = 0.02 if i % 2 else -0.02  # which way round the half turn goes
        legs.append(Waypoint(0.0, 1.0, 3.0, heading_rad=-math.pi / 2 + side))
        legs.append(Waypoint(0.0, 0.0, 3.0, heading_rad=math.pi / 2 + side))
    return Scenario(
        "shuttle", "calibration test", (0.0, 0.0, math.pi / 2), tuple(legs), initial_dwell_s=3.0
    )


RIG = RigConfig(gyro_params=GyroParams(scale_factor=GYRO_SCALE, scale_error_sigma=0.0))


def _unit_bias(scenario: Scenario, seed: int, rig: RigConfig | None = None) -> float:
    """The bias of the gyro unit the simulator draws for ``seed`` (what calibration aims at)."""
    kwargs = {"rig": rig} if rig is not None else {}
    sim = make_simulator(
        "kinematic",
        world=scenario.world(),
        robot_true=LAB_ROBOT_TRUE,
        seed=seed,
        start_pose=scenario.start_pose,
        **kwargs,
    )
    try:
        return sim.rig.models.gyro.true_bias_rad_s
    finally:
        sim.close()


def _known(log: Log, bias_rad_s: float) -> Calibration:
    """The simulator's calibration: its true robot over the nominal one, the unit's bias."""
    true, nominal = LAB_ROBOT_TRUE, log.robot
    return Calibration(
        epsilon=true.wheelbase_m / nominal.wheelbase_m,
        c_left=true.left_diameter_m / nominal.left_diameter_m,
        c_right=true.right_diameter_m / nominal.right_diameter_m,
        gyro_bias_rad_s=bias_rad_s,
    )


@pytest.fixture(scope="module")
def shuttle():
    log = run_scenario(_shuttle(), seed=SEED, rig=RIG)
    return log, calibrate_log(log)


def test_gyro_bias_is_the_units_own(shuttle):
    _, cal = shuttle
    e = cal.estimates["gyro_bias_rad_s"]
    assert abs(e.value - _unit_bias(_shuttle(), SEED, RIG)) < 3 * e.std
    assert e.std < 0.1 * abs(e.value)


def test_gyro_scale_is_the_one_the_turns_show(shuttle):
    """Against the beacon's heading, the gyro's scale over the half turns; the truth's
    turns measure it too (the gyro's instant samples of a ramped turn add a few tenths of
    a per cent to the 2 % it was built with)."""
    log, cal = shuttle
    e = cal.estimates["gyro_scale"]
    stops = still_stops(log)
    t = log.gyro["t"].to_numpy()
    w = log.gyro["omega_z"].to_numpy() - cal.estimates["gyro_bias_rad_s"].value
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(t))])
    truth = log.ground_truth
    heading = np.unwrap(truth["theta"].to_numpy())
    a, b = stops.end[:-1], stops.start[1:]
    true_turn = np.interp(t[b], truth["t"], heading) - np.interp(t[a], truth["t"], heading)
    gyro_turn = cum[b] - cum[a]
    k_truth = float(gyro_turn @ true_turn / (true_turn @ true_turn))
    assert abs(e.value - k_truth) < 3 * e.std
    assert abs(e.value - GYRO_SCALE) < 0.01
    assert e.std < 0.005


def test_wheels_and_wheelbase_are_the_true_robots(shuttle):
    log, cal = shuttle
    known = _known(log, 0.0)
    for key in ("c_left", "c_right", "epsilon"):
        e = cal.estimates[key]
        assert abs(e.value - getattr(known, key)) < 3 * e.std, key
        assert e.std < 0.015, key  # informative: the errors are 3.6-4.8 %
    # the wheels differ by 0.6 %: the estimate tells which is the larger
    assert cal.estimates["c_right"].value > cal.estimates["c_left"].value


def test_write_round_trips_and_keeps_the_rest(shuttle, tmp_path, cli):
    log, _ = shuttle
    path = write_log(log, tmp_path / "log")
    code, out, err = cli("calibrate", path, "--write", "--no-mount")
    assert code == 0 and "gyro_bias_rad_s" in out and "[calibration] written" in err
    written = read_log(path)
    result = calibrate_log(written, mount=False)
    assert Calibration.from_meta(written.meta) == result.calibration()  # same again
    for table in ("robot", "source"):
        assert written.meta[table] == read_log(write_log(log, tmp_path / "orig")).meta[table]
    assert written.meta["sensors"]["gyro"] == log.meta["sensors"]["gyro"]
    est = written.meta["calibration_estimates"]["epsilon"]
    assert est["std"] > 0 and est["how"]
    assert cli("validate", path)[0] == 0


def test_a_log_without_motion_is_one_line_naming_it(tmp_path, cli, valid_log_dir):
    log = read_log(valid_log_dir)
    only_gyro = write_log(Log(log.meta, {"gyro": log.gyro}), tmp_path / "gyro_only")
    code, out, err = cli("calibrate", only_gyro)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and str(only_gyro) in err and "odometry.csv" in err


@pytest.mark.slow
def test_experiment2_after_calibrate_as_with_the_known_calibration():
    """Issue 16's defect: a simulated experiment 2 localized as it comes (its meta.toml
    states the gyro's nominal 0.3 deg/s bias, not this unit's, which Eq. 9's spread puts
    elsewhere) strays; after ``calibrate`` the thesis's methods give Table 3's errors
    or better, within 1.5 points of the same log with the simulator's own calibration."""
    sc = get_scenario("exp2")
    log = run_scenario(sc, seed=0)
    cal = calibrate_log(log, mount=False)
    ours = Log({**log.meta, "calibration": cal.calibration().to_meta()}, log.streams)
    known = calibrated(log, _known(log, _unit_bias(sc, 0)))

    def pct(lg, method):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            r = evaluate(log.ground_truth, localize(lg, method))
        return r["error_pct_of_distance"]["mean"]

    # measured 10.2 % as it comes (76 % as filed, before the log stated its gyro), 1.7 %
    assert pct(log, "gyrodometry") > 3.0 * pct(ours, "gyrodometry")
    for method in ("gyrodometry", "method1", "method2"):
        e_ours, e_known = pct(ours, method), pct(known, method)
        assert e_ours <= THESIS_TABLE3_PCT["experiment2"][method][1], method
        assert abs(e_ours - e_known) <= 1.5, (method, e_ours, e_known)


def test_an_estimated_mount_is_written_only_where_the_log_states_none():
    from indoorloc.calibration.from_log import Estimate, LogCalibration

    yaw = Estimate(0.1, 0.01, "rad", "test")
    stated = {"sensors": {"northstar": {"mount": {"x_m": -0.1, "y_m": 0.0, "theta_rad": 0.0}}}}
    kept = LogCalibration({"beacon_mount_theta_rad": yaw}, mount_stated=True).to_meta(stated)
    assert kept["sensors"] == stated["sensors"]
    assert kept["calibration_estimates"]["beacon_mount_theta_rad"]["value"] == 0.1
    new = LogCalibration({"beacon_mount_theta_rad": yaw}, mount_stated=False).to_meta(stated)
    assert new["sensors"]["northstar"]["mount"] == {"x_m": -0.1, "y_m": 0.0, "theta_rad": 0.1}
    assert "mount" not in stated["sensors"].get("beacon", {})  # the input is not changed
