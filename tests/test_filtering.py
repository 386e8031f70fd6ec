"""The filtering chapter's examples: the Bayes filter, the Kalman filters, the sigma points."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from indoorloc.experiments import consistent_filter as cf
from indoorloc.experiments import filtering as fx
from indoorloc.simulation.scenarios import DISTANCE_SCALE_ERROR

SURVEYED = replace(fx.Corridor(), start_width_m=None)


@pytest.mark.parametrize("travel_m", [0.1, 0.1033, -0.047])
def test_motion_kernel_shifts_by_the_travel_and_adds_its_variance(travel_m):
    cell, var = 0.005, 4e-5
    offset, kernel = fx.motion_kernel(travel_m, var, cell)
    assert len(kernel) % 2 == 1 and abs(kernel.sum() - 1.0) < 1e-12
    j = (np.arange(len(kernel)) - len(kernel) // 2) * cell
    mean = offset * cell + kernel @ j
    assert abs(mean - travel_m) < 1e-9
    assert abs(kernel @ (j - (mean - offset * cell)) ** 2 - var) < 1e-3 * var


def test_grid_prediction_conserves_probability_and_moves_the_mean():
    run = fx.corridor_run(seed=3)
    grid = fx.grid_bayes(run)
    assert np.abs(grid["prior"].sum(axis=1) - 1.0).max() < 1e-9
    k = int(np.flatnonzero(np.isfinite(run.fix_m))[0])
    # before the first fix, every step moves the mean by the reading and adds q |u|
    du = np.diff(grid["mean_m"][:k])
    assert np.abs(du - run.travel_m[: k - 1]).max() < 1e-9
    dvar = np.diff(grid["std_m"][:k] ** 2)
    q = run.corridor.travel_var_m2_per_m * np.abs(run.travel_m[: k - 1])
    assert np.abs(dvar - q).max() < 1e-3 * q.max()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_kalman_filter_is_the_grid_filter_for_gaussian_beliefs(seed):
    run = fx.corridor_run(SURVEYED, seed=seed)
    grid, kf = fx.grid_bayes(run), fx.kalman_1d(run)
    assert np.abs(grid["mean_m"] - kf["mean_m"]).max() < 1e-6
    assert np.abs(grid["std_m"] / kf["std_m"] - 1.0).max() < 1e-4


def test_a_flat_start_parts_the_filters_at_the_first_fix_only():
    run = fx.corridor_run(seed=0)
    grid, kf = fx.grid_bayes(run), fx.kalman_1d(run)
    k = int(np.flatnonzero(np.isfinite(run.fix_m))[0])
    # predictions keep the first two moments of any belief
    assert np.abs(grid["std_m"][:k] / kf["std_m"][:k] - 1.0).max() < 1e-3
    # the product of a flat prior and a Gaussian is narrower than the Gaussian filter says
    assert grid["std_m"][k] < 0.9 * kf["std_m"][k]
    last = int(np.flatnonzero(np.isfinite(run.fix_m))[-1])
    assert abs(grid["mean_m"][last] - kf["mean_m"][last]) < 2e-3


def test_gain_is_a_ratio_of_variances_and_settles_at_the_riccati_value():
    run = fx.corridor_run(seed=0)
    kf = fx.kalman_1d(run)
    c = run.corridor
    fix = np.flatnonzero(np.isfinite(run.fix_m))
    prior_var = kf["std_m"][fix - 1] ** 2 + c.travel_var_m2_per_m * np.abs(run.travel_m[fix - 1])
    r = c.fix_std_m**2
    assert np.abs(kf["gain"][fix] - prior_var / (prior_var + r)).max() < 1e-12
    q = c.travel_var_m2_per_m * c.speed_m_s * c.step_s
    steady = 0.5 * (q + math.sqrt(q * q + 4 * q * r))
    assert abs(kf["gain"][fix[-1]] - steady / (steady + r)) < 2e-3
    assert np.all(np.isnan(np.delete(kf["gain"], fix)))


@pytest.mark.parametrize("seed", range(5))
def test_the_tyre_scale_is_learnt_from_position_fixes(seed):
    true = 1.0 / (1.0 + DISTANCE_SCALE_ERROR)
    run = fx.corridor_run(replace(SURVEYED, tyre_scale=true), seed=seed)
    kf2, kf1 = fx.tyre_scale_kf(run), fx.kalman_1d(run)
    c, sd = kf2["mean"][-1, 1], kf2["std"][-1, 1]
    assert abs(c - true) < 3 * sd and sd < 0.015
    e2 = abs(kf2["mean"][-1, 0] - run.x_true_m[-1])
    e1 = abs(kf1["mean_m"][-1] - run.x_true_m[-1])
    assert e2 < 3 * kf2["std"][-1, 0]
    assert e1 > 2 * kf1["std_m"][-1] and e2 < e1  # the scale-blind filter is overconfident


def test_sigma_points_place_a_wide_headings_mean_where_the_samples_do():
    res = fx.propagate_prior(theta_std_rad=math.radians(30.0), samples=4000)
    expected = math.exp(-0.5 * math.radians(30.0) ** 2)  # E[cos theta], 1 m ahead
    assert abs(res["samples_mean"][0] - expected) < 0.01
    assert abs(res["ukf_mean"][0] - expected) < 0.02
    assert res["ekf_mean"][0] - expected > 0.1
    # along the track the EKF sees only the start's 2 cm; the arc is tens of cm deep
    assert res["ekf_cov"][0, 0] < 0.1 * res["samples_cov"][0, 0]


def test_a_narrow_heading_is_carried_alike_by_all_three():
    res = fx.propagate_prior(theta_std_rad=math.radians(1.0), samples=4000)
    assert np.abs(res["ekf_mean"] - res["ukf_mean"]).max() < 1e-3
    assert np.abs(res["ekf_cov"] - res["ukf_cov"]).max() < 1e-5


def test_the_chapters_printed_jacobians_are_the_librarys():
    worst = fx.written_jacobians(np.random.default_rng(1), cases=100)
    assert max(worst.values()) < 1e-6, worst


def test_particles_hold_both_northstar_headings_then_drop_the_wrong_one():
    log = cf.matched_log(
        np.random.default_rng(4), replace(cf.STOPS, duration_s=3.0), start_pose=(0.5, 0.5, 1.0)
    )
    first, later = fx.particle_snapshots(log, [0.1, 2.0])

    def share(s, sign):
        d = np.remainder(s["particles"][:, 2] - sign * s["truth"][2] + math.pi, 2 * math.pi)
        return np.mean(np.abs(d - math.pi) < math.radians(15.0))

    assert share(first, 1) > 0.05 and share(first, -1) > 0.05
    assert share(later, 1) > 0.9 and share(later, -1) < 0.02
