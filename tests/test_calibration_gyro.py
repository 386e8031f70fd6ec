"""Gyro calibration: bias at rest, Allan deviation, standing time, scale factor."""

import math

import numpy as np
import pytest

from indoorloc.calibration import (
    AllanNoise,
    allan_deviation,
    bias_from_stationary,
    fit_allan_noise,
    scale_from_turns,
    stand_still_time,
    stationary_mask,
)

DT = 0.01  # 100 Hz
N_ARW = math.radians(0.05)  # ADXRS150: 0.05 deg/s/sqrt(Hz)


def white(rng, n, density=N_ARW):
    # white rate noise of density N sampled at 1/DT has a per-sample std of N / sqrt(DT)
    return rng.normal(0.0, density / math.sqrt(DT), n)


def test_ramp_has_the_closed_form_allan_deviation():
    # IEEE 952 Annex C: a rate ramp R gives sigma(tau) = R tau / sqrt(2), exactly
    r = 1e-3
    t = np.arange(5000) * DT
    tau, adev = allan_deviation(r * t, DT)
    assert np.allclose(adev, r * tau / math.sqrt(2), rtol=1e-9)
    tau, adev = allan_deviation(np.full(100, 0.3), DT)
    assert np.all(adev < 1e-12)  # a constant bias is invisible (round-off only)


def test_white_noise_falls_as_one_over_root_tau():
    rng = np.random.default_rng(0)
    w = white(rng, 200_000)  # 2000 s
    tau, adev = allan_deviation(w, DT, m=[10, 100, 1000])
    expected = N_ARW / np.sqrt(tau)
    # relative error of an overlapping ADEV is about 1/sqrt(2 T / tau) / 1.2: 1.2 % .. 12 %
    assert np.all(np.abs(adev / expected - 1) < [0.03, 0.06, 0.2])


def test_rate_random_walk_grows_as_root_tau():
    rng = np.random.default_rng(1)
    k = math.radians(0.01)  # rad/s/sqrt(s)
    w = np.cumsum(rng.normal(0.0, k * math.sqrt(DT), 400_000))
    tau, adev = allan_deviation(w, DT, m=[100, 1000])
    assert np.all(np.abs(adev / (k * np.sqrt(tau / 3)) - 1) < [0.05, 0.15])


def test_noise_model_fit_recovers_arw_and_rrw():
    rng = np.random.default_rng(2)
    k = math.radians(0.002)
    n = 400_000
    w = white(rng, n) + np.cumsum(rng.normal(0.0, k * math.sqrt(DT), n))
    tau, adev = allan_deviation(w, DT)
    noise = fit_allan_noise(tau, adev, duration_s=n * DT)
    assert noise.arw_rad_s_sqrt_hz == pytest.approx(N_ARW, rel=0.01)
    # K trades off against the flat B term over a 4000 s record: within 30 %
    assert noise.rrw_rad_s_sqrt_s == pytest.approx(k, rel=0.3)


def test_stand_still_time():
    white_only = AllanNoise(N_ARW, 0.0, 0.0)
    # white noise alone: sigma(T) = N / sqrt(T), so T = (N / a)^2
    a = math.radians(0.02)
    assert stand_still_time(a, white_only) == pytest.approx((N_ARW / a) ** 2, rel=1e-9)
    # a bias-instability floor above the wanted accuracy makes it impossible
    floored = AllanNoise(N_ARW, math.radians(0.05), 0.0)
    assert stand_still_time(a, floored) == math.inf
    # rate random walk: the answer sits below the curve's minimum and meets the accuracy
    rrw = AllanNoise(N_ARW, 0.0, math.radians(0.001))
    t = stand_still_time(a, rrw)
    assert t > (N_ARW / a) ** 2
    assert float(rrw.adev(t)) == pytest.approx(a, rel=1e-9)


def test_bias_from_60_s_at_rest():
    """The thesis's method: the mean at rest; its standard error is N / sqrt(T)."""
    rng = np.random.default_rng(3)
    bias = math.radians(0.3)  # the thesis's gyro
    n = 6000  # 60 s
    errs, sds = [], []
    for _ in range(300):
        est = bias_from_stationary(np.arange(n) * DT, bias + white(rng, n))
        errs.append(est.bias_rad_s - bias)
        sds.append(est.std_rad_s)
    assert np.mean(sds) == pytest.approx(N_ARW / math.sqrt(n * DT), rel=0.02)
    assert np.std(errs) == pytest.approx(N_ARW / math.sqrt(n * DT), rel=0.15)
    # 0.02 deg/s is three standard errors of a 60 s mean on an ADXRS150-class gyro
    assert np.max(np.abs(errs)) < math.radians(0.02)


def test_scale_from_turns_cancels_a_bias_error_when_turning_both_ways():
    k, bias = 1.02, math.radians(0.3)
    theta = np.array([2 * math.pi, -2 * math.pi, 4 * math.pi, -4 * math.pi])
    dur = np.array([20.0, 20.0, 40.0, 40.0])
    integral = k * theta + bias * dur
    assert scale_from_turns(integral, dur, theta, bias).scale == pytest.approx(k, rel=1e-12)
    wrong = scale_from_turns(integral, dur, theta, bias + math.radians(0.1))
    assert wrong.scale == pytest.approx(k, rel=1e-12)
    one_way = scale_from_turns(integral[::2], dur[::2], theta[::2], bias + math.radians(0.1))
    assert abs(one_way.scale - k) > 1e-3  # turning one way only does not cancel it


def test_stationary_mask_keeps_a_margin_around_motion():
    t_enc = np.arange(0.0, 10.0, 0.025)
    moving = (t_enc >= 4.0) & (t_enc < 6.0)
    t = np.arange(0.0, 9.97, 0.01)  # inside the encoder stream's span
    still = stationary_mask(t, t_enc, moving, margin_s=0.5)
    assert np.all(still[(t < 3.45) | (t > 6.5)])
    assert not np.any(still[(t > 3.55) & (t < 6.45)])


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="finite"):
        allan_deviation([0.0, np.nan, 0.0, 0.0], DT)
    with pytest.raises(ValueError, match="dt_s"):
        allan_deviation(np.zeros(10), 0.0)
    with pytest.raises(ValueError, match="differ"):
        bias_from_stationary([0.0, 1.0], [0.0, 1.0, 2.0])
