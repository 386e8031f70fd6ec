"""Speed rig and estimators: the motor's fit, Eq. 15-18, each estimator's error bound."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from indoorloc.estimators.speed import (
    RPM,
    TABLE1_HIGH,
    TABLE1_LOW,
    adaptive_speed,
    classical_speed,
    kalman_speed,
    least_squares_speed,
    mt_speed,
    relative_error_percent,
    sampling_time_exponential,
    sampling_time_linear,
    sampling_time_nonlinear,
    t_method_speed,
)
from indoorloc.experiments import speed_estimation as se
from indoorloc.sensors.encoder import IncrementalEncoder
from indoorloc.simulation.motor_rig import (
    RIG_ENCODER,
    RIG_MOTOR,
    DaqCounter,
    RigParams,
    fit_motor,
    run_rig,
    steady_speed_rad_s,
)

PITCH = RIG_ENCODER.rad_per_count


# --- the rig -------------------------------------------------------------------------------


def test_fitted_motor_reaches_the_thesis_speeds():
    assert steady_speed_rad_s(RIG_MOTOR, 3.0) / RPM == pytest.approx(1620.0, rel=1e-12)
    assert steady_speed_rad_s(RIG_MOTOR, 5.0) / RPM == pytest.approx(2866.0, rel=1e-12)
    for volts, rpm in ((3.0, 1620.0), (5.0, 2866.0)):
        run = run_rig(volts, 0.2, from_rest=False)
        # RK4 holds the steady state; ripple averages out over whole ripple periods
        assert run.omega_rad_s.mean() / RPM == pytest.approx(rpm, rel=2e-4)


def test_settling_time_and_electrical_time_constant():
    run = run_rig(3.0, 0.7)
    w_end = steady_speed_rad_s(RIG_MOTOR, 3.0)
    outside = np.flatnonzero(np.abs(run.omega_rad_s - w_end) > 0.02 * w_end)
    # fit_motor sets the 2 % settling time to 0.5 s (the electrical lag adds < 1 ms)
    assert run.t_s[outside[-1]] == pytest.approx(0.5, abs=0.005)
    assert RIG_MOTOR.inductance_h / RIG_MOTOR.resistance_ohm * RigParams().sim_rate_hz >= 5


def test_fit_motor_rejects_an_impossible_torque_constant():
    with pytest.raises(ValueError, match="torque constant"):
        fit_motor(torque_constant_nm_a=0.05)


def test_tachometer_reads_the_gate_mean_with_its_calibration_error():
    run = run_rig(5.0, 0.5, from_rest=False)
    tp = run.params.tachometer
    gate_mean = np.interp(run.tach_gate_start_s + tp.gate_s, run.t_s, run.theta_rad)
    gate_mean = (gate_mean - np.interp(run.tach_gate_start_s, run.t_s, run.theta_rad)) / tp.gate_s
    rel = run.tach_rpm * RPM / gate_mean - 1.0
    # scale error 2e-4, noise 5e-5 and 0.1 rpm rounding (1.7e-5 at 2866 rpm)
    assert np.all(np.abs(rel - tp.scale_error) < 4 * tp.noise_fraction + 2e-5)


# --- Eq. 15-18 -------------------------------------------------------------------------------


def test_sampling_times_of_table1_at_the_thesis_speeds():
    w_low, w_high = 1620 * RPM, 2866 * RPM
    # Eq. 15, same units: K_EXP / e at w = w0
    assert sampling_time_exponential(w_low, TABLE1_LOW) == pytest.approx(0.0024 / math.e)
    assert sampling_time_exponential(w_high, TABLE1_HIGH) == pytest.approx(0.003 / math.e)
    # Eq. 15 with rad/s over the printed rpm: exp(-2 pi / 60)
    mixed = sampling_time_exponential(w_low, TABLE1_LOW, mixed_units=True)
    assert mixed == pytest.approx(0.0024 * math.exp(-2 * math.pi / 60))
    # Eq. 16 in rad/s: 1 ms - 1.27e-6 * 169.65 rad/s; in rpm it would be negative
    assert sampling_time_linear(w_low, TABLE1_LOW) == pytest.approx(1e-3 - 1.27e-6 * w_low)
    assert sampling_time_linear(w_low, TABLE1_LOW, speed_in_rpm=True) < 0
    assert sampling_time_linear(w_high, TABLE1_HIGH) == pytest.approx(0.995e-3, abs=1e-6)
    # Eq. 17: K_NL at a steady speed, shorter while accelerating, T_s0 before any speed
    assert sampling_time_nonlinear(w_low, w_low, TABLE1_LOW) == pytest.approx(1e-3)
    assert sampling_time_nonlinear(1.1 * w_high, w_high, TABLE1_HIGH) == pytest.approx(0.9e-3 / 1.1)
    assert sampling_time_nonlinear(0.0, 0.0, TABLE1_LOW) == TABLE1_LOW.ts0_s


@settings(max_examples=30, deadline=None)
@given(w1=st.floats(0.0, 500.0), w2=st.floats(0.0, 500.0))
def test_sampling_time_falls_as_speed_rises(w1, w2):
    lo, hi = sorted((w1, w2))
    for p in (TABLE1_LOW, TABLE1_HIGH):
        assert sampling_time_exponential(hi, p) <= sampling_time_exponential(lo, p)
        assert sampling_time_linear(hi, p) <= sampling_time_linear(lo, p)


def test_relative_error_is_eq18():
    np.testing.assert_allclose(relative_error_percent([103.0, 95.0], [100.0, 100.0]), [3.0, -5.0])


# --- each estimator on a constant speed, ideal encoder, no jitter ------------------------------


@pytest.fixture(scope="module")
def constant_speed():
    """An ideal rig encoder at 1620 rpm (plus a phase) for 0.3 s, read without jitter."""
    w = 1620 * RPM
    t = np.arange(0.0, 0.3 + 1e-9, 5e-5)
    p = RIG_ENCODER.ideal()
    enc = IncrementalEncoder(p, np.random.default_rng(0))
    th = w * t + 0.3 * PITCH
    start = int(enc.counts(th[:1])[0])
    te, ce = enc.edges(t, th)
    counter = DaqCounter(te, ce, start, 0.0, np.random.default_rng(0))
    tk = np.arange(1, 300) * 1e-3
    return w, te, ce, counter, tk


def test_window_methods_are_within_one_count_per_window(constant_speed):
    w, _, _, counter, _ = constant_speed
    t, est = classical_speed(counter, 0.3, 1e-3, PITCH)
    assert np.max(np.abs(est - w)) <= PITCH / 1e-3 * (1 + 1e-9)
    # the counts telescope: the mean over K windows is within one count over K T
    assert abs(est.mean() - w) <= PITCH / (t.size * 1e-3) * (1 + 1e-9)
    for law in ("linear", "nonlinear", "exponential"):
        _, est_n, tn = adaptive_speed(law, counter, 0.3, PITCH, TABLE1_LOW)
        assert np.all(np.abs(est_n - w) <= PITCH / tn * (1 + 1e-9))


def test_edge_methods_reach_the_capture_clock_limit(constant_speed):
    w, te, ce, _, tk = constant_speed
    tick = 1e-7
    edge_period = PITCH / w
    est = t_method_speed(te, ce, tk, PITCH)
    # one edge period timed to +/- one tick
    assert np.nanmax(np.abs(est / w - 1)) <= tick / (edge_period - tick)
    est = mt_speed(te, ce, tk, PITCH)
    window = 13 * edge_period  # at least 13 edges fall in each 1 ms window
    assert np.nanmax(np.abs(est / w - 1)) <= tick / (window - tick)
    est = least_squares_speed(te, ce, tk, PITCH, n_edges=512)
    assert np.nanmax(np.abs(est / w - 1)) < 2e-6
    est = kalman_speed(te, ce, tk, PITCH, 10e6)
    assert np.nanmax(np.abs(est[tk > 0.15] / w - 1)) < 1e-4


def test_least_squares_rejects_a_window_too_short():
    with pytest.raises(ValueError, match="n_edges"):
        least_squares_speed(np.zeros(3), np.arange(3), np.zeros(1), PITCH, n_edges=2)


# --- delays and the rig's errors ---------------------------------------------------------------


def test_delays_on_a_ramp():
    w = 1620 * RPM
    d = se.ramp_delays(w)
    # a difference over T lags by T / 2
    assert d["classical"] == pytest.approx(0.5e-3, abs=0.05e-3)
    assert d["mt_method"] == pytest.approx(0.5e-3, abs=0.05e-3)
    # a line through one revolution of edges: half a revolution behind the newest edge
    assert d["least_squares"] == pytest.approx(math.pi / w, rel=0.03)
    assert d["t_method"] < 0.1e-3
    assert 0 < d["kalman"] < 2e-3


@pytest.fixture(scope="module")
def low_case():
    return se.case("low", duration_s=1.6, t_from_s=0.8)


def test_classical_error_is_quantisation_plus_sampling_jitter(low_case):
    run = low_case["run"]
    t, est = low_case["estimates"]["classical"]
    sel = t >= 0.8
    truth = run.true_speed_at(t[sel])
    rel = est[sel] / truth - 1
    # one count of quantisation (random phase) and two jittered latch instants
    n = truth.mean() * 1e-3 / PITCH
    frac = n - math.floor(n)
    predicted = math.sqrt(frac * (1 - frac) / n**2 + 2 * (run.params.sample_jitter_s / 1e-3) ** 2)
    # 800 samples: the RMS is known to about 1 / sqrt(2 * 800) = 2.5 %
    assert np.sqrt(np.mean(rel**2)) == pytest.approx(predicted, rel=0.08)


def test_rig_errors_meet_the_targets(low_case):
    err = low_case["errors"]
    lo, hi = se.THESIS_TABLE2["low"]["classical"]
    assert lo <= err["classical"]["mean"] <= hi
    assert err["least_squares"]["max"] <= 0.1
    assert err["mt_method"]["mean"] <= 0.15
    assert err["t_method"]["mean"] > 0.5  # line errors enter the T method in full


def test_cli_json_has_the_issue_shape(cli):
    code, stdout, stderr = cli("run", "speed-estimation", "--json", "--quick")
    assert code == 0 and stderr == ""
    out = json.loads(stdout)
    assert set(out) == {"low", "high"}
    for speed in out.values():
        assert list(speed) == list(se.ESTIMATORS)
        for stats in speed.values():
            assert set(stats) == {"min", "max", "mean"}
            assert 0 <= stats["min"] <= stats["mean"] <= stats["max"]
    assert out["high"]["least_squares"]["max"] <= 0.1


def test_encoder_characterisation_shows_the_model_parameters():
    ch = se.encoder_characterisation()
    p = RIG_ENCODER
    # angle error: line offsets (std s pitches) plus a sine of amplitude A (variance A^2 / 2)
    expected = math.hypot(p.edge_position_std_counts * PITCH, p.eccentricity_rad / math.sqrt(2))
    assert np.std(ch["angle_error_rad"]) == pytest.approx(expected, rel=0.1)
    # intervals: difference of two independent offsets
    assert np.std(ch["interval_ratio"]) == pytest.approx(
        math.sqrt(2) * p.edge_position_std_counts, rel=0.1
    )
    r = ch["capture_rounding_s"]
    assert r.min() >= 0 and r.max() < 1 / p.capture_clock_hz
    lost = ch["fraction_lost"]
    # interval spread 1.4 %: none lost 5 % below the rate, (almost) all 5 % above
    assert np.all(lost[ch["rate_ratio"] <= 0.95 + 1e-9] == 0)
    assert np.all(lost[ch["rate_ratio"] >= 1.05 - 1e-9] > 0.99)
    assert 0.3 < float(np.interp(1.0, ch["rate_ratio"], lost)) < 0.7
