"""The gyro model's statistics (thesis Sec. 4.3, Eq. 9-11)."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from indoorloc.sensors.gyro import Gyro, GyroParams

DEFAULT = GyroParams()


def _times(n, rate_hz=DEFAULT.rate_hz):
    return np.arange(n) / rate_hz


def test_stationary_mean_is_the_units_bias_and_std_the_white_noise():
    gyro = Gyro(DEFAULT, np.random.default_rng(1))
    n = 20_000
    out = gyro.measure(_times(n), np.zeros(n))
    sigma = DEFAULT.noise_sigma_rad_s
    # standing still, the scale error multiplies zero: mean = bias, spread = white noise
    assert abs(out.mean() - gyro.true_bias_rad_s) < 4 * sigma / math.sqrt(n)
    # sample std of n normals: relative standard error 1/sqrt(2n) = 0.5 %; allow 4 of them
    assert out.std(ddof=1) == pytest.approx(sigma, rel=4 / math.sqrt(2 * n))


def test_turn_on_biases_centre_on_the_thesis_0p3_deg_s():
    biases = np.array([Gyro(DEFAULT, np.random.default_rng(s)).true_bias_rad_s for s in range(400)])
    tol = 4 * DEFAULT.bias_sigma_rad_s / math.sqrt(len(biases))
    assert abs(np.degrees(biases.mean()) - 0.3) < np.degrees(tol)
    assert biases.std(ddof=1) == pytest.approx(DEFAULT.bias_sigma_rad_s, rel=0.15)


def test_scale_error_is_gauss_markov_with_the_set_correlation_time():
    # noise-free, unbiased gyro turning at 1 rad/s: the output minus 1 is B_s itself
    p = replace(
        DEFAULT,
        bias_sigma_rad_s=0.0,
        bias_rad_s=0.0,
        noise_density_rad_s_rthz=0.0,
        scale_error_sigma=0.05,
        scale_error_corr_time_s=2.0,
    )
    n = 100_000
    s = Gyro(p, np.random.default_rng(2)).measure(_times(n), np.ones(n)) - 1.0
    dt = 1.0 / p.rate_hz
    phi_hat = np.dot(s[1:], s[:-1]) / np.dot(s[:-1], s[:-1])
    corr_time_hat = -dt / math.log(phi_hat)
    # std of the AR(1) estimate phi_hat is sqrt((1 - phi^2)/n) ~ 0.0013, i.e. 1.4 % in T
    assert corr_time_hat == pytest.approx(2.0, rel=0.06)
    # about n (1 - phi) / (1 + phi) = 2500 independent samples: 1.4 % on the std
    assert s.std() == pytest.approx(0.05, rel=0.06)


def test_irregular_sampling_keeps_the_correlation_exp_minus_dt_over_t():
    p = replace(
        DEFAULT,
        bias_sigma_rad_s=0.0,
        bias_rad_s=0.0,
        noise_density_rad_s_rthz=0.0,
        scale_error_sigma=1.0,
        scale_error_corr_time_s=1.0,
    )
    rng = np.random.default_rng(3)
    # pairs of samples 0.5 s apart, pairs far apart (independent)
    t = np.sort(np.concatenate([np.arange(20_000) * 20.0, np.arange(20_000) * 20.0 + 0.5]))
    s = Gyro(p, rng).measure(t, np.ones(t.size)) - 1.0
    rho = np.corrcoef(s[0::2], s[1::2])[0, 1]
    # correlation of 20 000 pairs: standard error (1 - rho^2)/sqrt(n) ~ 0.004
    assert rho == pytest.approx(math.exp(-0.5), abs=0.02)


def test_saturates_at_plus_minus_180_deg_s():
    gyro = Gyro(DEFAULT, np.random.default_rng(4))
    rates = np.radians([-500.0, -181.0, 500.0, 250.0])
    out = gyro.measure(_times(4), rates)
    np.testing.assert_array_equal(np.degrees(out), [-180.0, -180.0, 180.0, 180.0])


def test_bias_warmup_follows_eq_10():
    p = replace(DEFAULT, noise_density_rad_s_rthz=0.0, scale_error_sigma=0.0, bias_warmup_s=30.0)
    gyro = Gyro(p, np.random.default_rng(5))
    t = _times(3000) + 100.0  # the transient starts at the first sample
    out = gyro.measure(t, np.zeros(t.size))
    expected = gyro.true_bias_rad_s * (1.0 - np.exp(-(t - t[0]) / 30.0))
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-15)


@settings(max_examples=25, deadline=None)
@given(
    cuts=st.lists(st.integers(min_value=1, max_value=399), max_size=12, unique=True),
    seed=st.integers(min_value=0, max_value=2**32 - 1),
)
def test_chunked_calls_equal_one_call(cuts, seed):
    n = 400
    t = _times(n)
    omega = np.sin(t)
    whole = Gyro(DEFAULT, np.random.default_rng(seed)).measure(t, omega)
    gyro = Gyro(DEFAULT, np.random.default_rng(seed))
    edges = [0, *sorted(cuts), n]
    parts = [gyro.measure(t[a:b], omega[a:b]) for a, b in itertools.pairwise(edges)]
    np.testing.assert_allclose(np.concatenate(parts), whole, rtol=0, atol=1e-15)


def test_one_sample_at_a_time_equals_one_call():
    n = 200
    t = _times(n)
    omega = np.cos(t)
    whole = Gyro(DEFAULT, np.random.default_rng(6)).measure(t, omega)
    gyro = Gyro(DEFAULT, np.random.default_rng(6))
    single = np.concatenate([gyro.measure(t[i : i + 1], omega[i : i + 1]) for i in range(n)])
    np.testing.assert_allclose(single, whole, rtol=0, atol=1e-15)


def test_long_series_stays_finite():
    # 10^5 correlation times: the block-wise Gauss-Markov recursion must not overflow
    p = replace(DEFAULT, scale_error_corr_time_s=0.1)
    out = Gyro(p, np.random.default_rng(7)).measure(_times(100_000), np.ones(100_000))
    assert np.all(np.isfinite(out))
    assert np.std(out - 1.0) == pytest.approx(
        math.hypot(p.scale_error_sigma, p.noise_sigma_rad_s), rel=0.05
    )


def test_bad_input_is_a_clear_error():
    gyro = Gyro(DEFAULT, np.random.default_rng(8))
    with pytest.raises(ValueError, match="equal length"):
        gyro.measure(_times(3), np.zeros(2))
    gyro.measure(_times(3), np.zeros(3))
    with pytest.raises(ValueError, match="strictly increasing"):
        gyro.measure(_times(3), np.zeros(3))
    with pytest.raises(ValueError, match="rate_hz"):
        GyroParams(rate_hz=0.0)
