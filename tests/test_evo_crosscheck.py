"""Our ATE against evo's (Grupp 2017) on the sample log: a development-only check.

evo is GPL-licensed, so it is never imported by ``lib/``; this test is skipped where it
is not installed (``environment.txt`` pins it under "development-only checks").
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from indoorloc.evaluation import associate, evaluate
from indoorloc.fusion import localize
from indoorloc.logs import read_log

evo_traj = pytest.importorskip("evo.core.trajectory")
evo_metrics = pytest.importorskip("evo.core.metrics")
evo_sync = pytest.importorskip("evo.core.sync")

SAMPLE = Path(__file__).resolve().parents[1] / "data" / "demo_pybullet_seed0"


def _trajectory(t, x, y, theta):
    xyz = np.column_stack([x, y, np.zeros(len(t))])
    zero = np.zeros(len(t))
    quat = np.column_stack([np.cos(theta / 2), zero, zero, np.sin(theta / 2)])
    return evo_traj.PoseTrajectory3D(positions_xyz=xyz, orientations_quat_wxyz=quat, timestamps=t)


def _evo_ape(ref, est) -> float:
    ape = evo_metrics.APE(evo_metrics.PoseRelation.translation_part)
    ape.process_data((ref, est))
    return float(ape.get_statistic(evo_metrics.StatisticsType.rmse))


@pytest.mark.parametrize("method", ["odometry", "ekf"])
def test_our_ate_matches_evo(method):
    log = read_log(SAMPLE)
    est = localize(log, method)
    ours = evaluate(log.ground_truth, est)["ate_rmse_m"]
    # same association (reference interpolated at the estimate's times): same number
    a = associate(log.ground_truth, est)
    ref = _trajectory(a.t_s, *a.truth.T)
    mine = _trajectory(a.t_s, *a.estimate.T)
    assert abs(_evo_ape(ref, mine) - ours) < 1e-9
    # evo's own association (nearest stamps, no interpolation; the reference is at 48 Hz)
    gt = log.ground_truth
    ref = _trajectory(*(gt[c].to_numpy() for c in ("t", "x", "y", "theta")))
    mine = _trajectory(*(est[c].to_numpy() for c in ("t", "x", "y", "theta")))
    ref, mine = evo_sync.associate_trajectories(ref, mine, max_diff=0.011)
    assert abs(_evo_ape(ref, mine) - ours) < 0.01 * ours
