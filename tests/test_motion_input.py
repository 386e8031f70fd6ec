"""One motion input for every estimator: gaps, duplicate stamps, missing streams.

The logs are :mod:`tests.synthetic` runs with noiseless sensors; each test changes the
wheel stream the way a real log goes wrong and checks where every registered estimator
ends against the truth.
"""

from __future__ import annotations

import numpy as np
import pytest
from synthetic import SyntheticRun, make_log, pose_error

from indoorloc.fusion import localize, make, method_names
from indoorloc.fusion.base import _METHODS
from indoorloc.fusion.motion_input import MotionInput
from indoorloc.logs import Log
from indoorloc.robot import PIONEER_3DX

COV0 = np.diag([1e-4, 1e-4, 1e-4])
"""A known start for every method (the particle filter otherwise starts uniform)."""

CALIBRATED = {"calibration": {"gyro_bias_rad_s": 0.0}}
"""The gyro's bias is known to be zero (the particle filter otherwise takes the thesis's)."""


def _run(segments, layout="ticks", beacon_every=0) -> Log:
    run = SyntheticRun(
        segments=segments, wheel_layout=layout, beacon_every=beacon_every, meta_extra=CALIBRATED
    )
    return make_log(run)


def _needs_beacon(name: str) -> bool:
    return any(group == ("beacon",) for group in _METHODS[name].requires_streams)


def _with_gap(log: Log, t_from_s: float, t_to_s: float) -> Log:
    """``log`` without the wheel samples stamped inside (t_from_s, t_to_s)."""
    w = log.wheels
    keep = ~((w.t > t_from_s + 1e-9) & (w.t < t_to_s - 1e-9))
    return Log(log.meta, {**log.streams, "wheels": w[keep].reset_index(drop=True)})


def _final_error_m(log: Log, name: str) -> float:
    out = localize(log, name, cov0=COV0)
    truth = log.ground_truth[["x", "y", "theta"]].iloc[-1].to_numpy()
    return float(pose_error(out[["x", "y", "theta"]].iloc[-1].to_numpy(), truth)[0, 0])


def _gap_logs(segments, layout: str, gap):
    """A log without and one with beacon fixes, both with a wheel gap."""
    return {beacon: _with_gap(_run(segments, layout, beacon), *gap) for beacon in (0, 1)}


@pytest.mark.parametrize("name", method_names())
def test_a_stop_during_a_wheel_gap_invents_no_motion(name):
    """Drive 0.5 m, stop; the wheel stream is silent for 5 s from the stop while the
    gyro goes on (issue 16: ekf, ukf and pf ended 2.95 m away)."""
    logs = _gap_logs(((0.25, 0.0, 2.0), (0.0, 0.0, 8.0)), "ticks", (2.0, 7.0))
    log = logs[1 if _needs_beacon(name) else 0]
    assert log.wheels.t.diff().max() == pytest.approx(5.0)
    assert _final_error_m(log, name) <= 0.02


@pytest.mark.parametrize("name", method_names())
def test_the_counts_after_a_gap_span_the_gap(name):
    """The robot speeds up from 0.1 to 0.3 m/s while the wheel stream is silent for 5 s:
    the counts that end the gap hold 1.5 m, not one sample's worth (and fixes during
    the gap do not count part of it twice)."""
    segments = ((0.1, 0.0, 3.0), (0.3, 0.0, 5.0), (0.0, 0.0, 3.0))
    logs = _gap_logs(segments, "ticks", (3.0, 8.0))
    log = logs[1 if _needs_beacon(name) else 0]
    assert _final_error_m(log, name) <= 0.02


@pytest.mark.parametrize("name", ["odometry", "gyrodometry", "ekf", "ukf", "pf", "ekf_scale"])
def test_a_duplicated_wheel_stamp_keeps_the_travel(name):
    """Every 10th count is stamped like the one before it: its travel joins the next
    interval instead of being lost (the tick reference must not move)."""
    log = _run(((0.2, 0.0, 10.0),))
    w = log.wheels.copy()
    t = w.t.to_numpy().copy()
    t[10:-1:10] = t[9:-2:10]
    w["t"] = t
    dup = Log(log.meta, {**log.streams, "wheels": w})
    lost_m = 9 * 0.2 * 0.1  # nine samples' travel
    assert _final_error_m(dup, name) <= 0.01
    assert _final_error_m(dup, name) == pytest.approx(_final_error_m(log, name), abs=0.05 * lost_m)


def _ticks(t_s, left, right):
    return t_s, {"ticks_left": left, "ticks_right": right}


def test_ticks_become_calibrated_travel_once():
    from indoorloc.fusion.odometry import Calibration

    cal = Calibration(c_left=0.99, c_right=1.02, epsilon=1.05)
    m = MotionInput(PIONEER_3DX, cal)
    m.reset(0.0)
    assert m.wheels(*_ticks(0.0, 100, 200)) is None  # a reference only
    dt, du_l, du_r = m.wheels(*_ticks(0.1, 1100, 1300))
    assert dt == pytest.approx(0.1)
    assert du_l == pytest.approx(1000 * PIONEER_3DX.metres_per_tick_left * 0.99, rel=1e-15)
    assert du_r == pytest.approx(1100 * PIONEER_3DX.metres_per_tick_right * 1.02, rel=1e-15)
    assert m.turn(du_l, du_r) == pytest.approx(
        (du_r - du_l) / (1.05 * PIONEER_3DX.wheelbase_m), rel=1e-15
    )
    step = m.step(0.1)
    assert step[1] == pytest.approx(0.5 * (du_l + du_r), rel=1e-14)


def test_held_speeds_time_out_and_the_gap_brings_its_whole_travel():
    m = MotionInput(PIONEER_3DX, wheel_timeout_s=0.5)
    m.reset(0.0)
    m.wheels(0.1, {"v_left": 0.2, "v_right": 0.2})
    travel = [m.step(0.1)[1]]
    for k in range(2, 40):  # 3.8 s without a wheel sample
        travel.append(m.step(0.1 * k)[1])
    assert sum(travel) == pytest.approx(0.2 * 0.6)  # 0.1 s sampled, then 0.5 s held
    assert travel[-1] == 0.0 and not m.is_still(3.9)
    m.wheels(4.0, {"v_left": 0.1, "v_right": 0.1})  # the mean over (0.1, 4.0]
    travel.append(m.step(4.0)[1])
    assert sum(travel) == pytest.approx(0.2 * 0.1 + 0.1 * 3.9, rel=1e-12)
    assert m.step(4.1)[1] == pytest.approx(0.1 * 0.1, rel=1e-12)  # then held as usual


def test_a_method_without_its_stream_names_it():
    log = make_log(SyntheticRun(beacon_every=0))
    with pytest.raises(ValueError, match=r"method 'northstar' needs beacon\.csv"):
        make("northstar", log)
    no_gyro = Log(log.meta, {k: v for k, v in log.streams.items() if k != "gyro"})
    with pytest.raises(ValueError, match=r"gyro\.csv"):
        make("gyrodometry", no_gyro)
    no_motion = Log(log.meta, {k: v for k, v in log.streams.items() if k != "wheels"})
    with pytest.raises(ValueError, match=r"wheels\.csv or odometry\.csv"):
        make("ekf", no_motion)
