"""The shared online machinery of every estimator."""

import math

import pytest

from indoorloc.fusion.base import _all_finite


@pytest.mark.parametrize(
    ("values", "expected"),
    [
        ([1.0, 2, -3.5], True),
        ([1.0, math.nan], False),
        ([math.inf, 1.0], False),
        ([-math.inf, math.inf], False),  # the sum is NaN; each term is the culprit anyway
        ([1e308, 1e308], True),  # the sum overflows; every value is still finite
        ([1.0, "room-2"], True),  # text in an extra column is not a measurement
        (["x", math.nan], False),
    ],
)
def test_all_finite(values, expected):
    assert _all_finite(values) is expected
