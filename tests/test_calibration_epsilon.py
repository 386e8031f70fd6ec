"""The thesis's wheelbase factor epsilon (Eq. 8) from ten turns read off a protractor."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from indoorloc.calibration import epsilon_least_squares, epsilon_trial_and_error

PROTRACTOR_STD = math.radians(1.0)


def ten_turns(rng, epsilon, ref_std=PROTRACTOR_STD):
    """Ten turns of 90-360 deg either way: odometry (epsilon = 1) and protractor."""
    true = rng.uniform(math.pi / 2, 2 * math.pi, 10) * rng.choice([-1.0, 1.0], 10)
    return true * epsilon, true + rng.normal(0.0, ref_std, 10)


@settings(max_examples=50, deadline=None)
@given(st.floats(0.9, 1.1), st.integers(0, 2**32 - 1))
def test_exact_angles_give_epsilon_exactly(epsilon, seed):
    odo, ref = ten_turns(np.random.default_rng(seed), epsilon, ref_std=0.0)
    est = epsilon_least_squares(odo, ref)
    assert est.epsilon == pytest.approx(epsilon, rel=1e-12)
    assert est.std < 1e-12


def test_uncertainty_is_calibrated():
    """Over many sets of ten turns the stated sigma matches the actual scatter."""
    rng = np.random.default_rng(1)
    z, err, sd = [], [], []
    for _ in range(2000):
        est = epsilon_least_squares(*ten_turns(rng, 1.03))
        z.append((est.epsilon - 1.03) / est.std)
        err.append(est.epsilon - 1.03)
        sd.append(est.std)
    z = np.array(z)
    # unbiased: mean error within 4 standard errors of the mean
    assert abs(np.mean(err)) < 4 * np.std(err) / math.sqrt(len(err))
    # scatter of the estimate equals the typical stated sigma (to ~5 %, 2000 sets)
    assert np.std(err) == pytest.approx(np.sqrt(np.mean(np.square(sd))), rel=0.06)
    # with 9 degrees of freedom, |z| < 1 about 65 % of the time (Student t, 9 dof: 0.657)
    assert np.mean(np.abs(z) < 1) == pytest.approx(0.657, abs=0.03)
    # a 1 deg protractor over ten turns of 90-360 deg pins epsilon well inside 1 %
    assert np.max(np.abs(err)) < 0.01 * 1.03


def test_known_reading_error_is_used_when_given():
    rng = np.random.default_rng(2)
    odo, ref = ten_turns(rng, 0.97)
    est = epsilon_least_squares(odo, ref, ref_std_rad=PROTRACTOR_STD)
    # std(k) = sigma / sqrt(sum odo^2), and epsilon = 1/k moves by std(k) epsilon^2
    assert est.std == pytest.approx(PROTRACTOR_STD / math.sqrt(odo @ odo) * est.epsilon**2)


def test_trial_and_error_lands_on_its_grid():
    rng = np.random.default_rng(3)
    odo, ref = ten_turns(rng, 1.03, ref_std=0.0)
    assert epsilon_trial_and_error(odo, ref, step=0.01) == pytest.approx(1.03, abs=1e-12)
    # a coarser grid can only be as good as its step
    got = epsilon_trial_and_error(odo, ref, step=0.02)
    assert round((got - 1) / 0.02) * 0.02 == pytest.approx(got - 1, abs=1e-12)
    assert abs(got - 1.03) <= 0.01 + 1e-12


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="counts differ"):
        epsilon_least_squares([1.0, 2.0], [1.0])
    with pytest.raises(ValueError, match="opposite"):
        epsilon_least_squares([1.0, 2.0], [-1.0, -2.0])
    with pytest.raises(ValueError, match="at least two"):
        epsilon_least_squares([1.0], [1.0])
