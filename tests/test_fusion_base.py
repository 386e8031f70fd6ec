"""The shared online machinery of every estimator."""

import math
from dataclasses import replace

import numpy as np
import pytest

from indoorloc.experiments.consistent_filter import MatchedConfig, matched_log
from indoorloc.fusion import localize, make
from indoorloc.fusion.base import COV_COLUMNS, Estimator, _all_finite, replay_order, start_pose

STOPS = MatchedConfig(duration_s=30.0, stop_every_s=10.0, stop_s=3.0)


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


@pytest.mark.parametrize("method", ["odometry", "ekf", "ekf_scale", "recommended"])
def test_streams_without_a_handler_change_nothing(method):
    """``localize`` replays only the streams a method reads and takes each row from
    ``estimate_row``: every message of the log fed to the method (the ground truth, which
    none reads; the gyro, which dead reckoning ignores), each row from ``pose`` and
    ``cov``, gives the same table."""
    log = matched_log(np.random.default_rng(2), replace(STOPS, landmark_period_s=0.5))
    got = localize(log, make(method, log))
    est = make(method, log)
    est.start(*start_pose(log))
    rows = {}
    for msg in log.messages(replay_order(est)):
        if est.process(msg):
            rows[msg.t_s] = (msg.t_s, *est.pose, *est.cov[np.triu_indices(3)])
    assert not est.handles("ground_truth") and est.handles("wheels")
    assert est.handles("gyro") is (method != "odometry")
    want = np.array(list(rows.values()))
    assert len(want) > 1000
    assert np.array_equal(got[["t", "x", "y", "theta", *COV_COLUMNS]], want, equal_nan=True)


def test_a_wrapper_with_its_own_process_gets_every_stream():
    class Wrapper(Estimator):
        def start(self, t_s, pose0, cov0=None):
            self.t_s = t_s

        @property
        def pose(self):
            return np.zeros(3)

        def process(self, msg):
            return False

    assert Wrapper().handles("ground_truth") and Wrapper().handles("wheels")
