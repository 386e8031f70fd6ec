"""Figures with a knob: what they compute, what they draw, and that they stay quiet."""

from __future__ import annotations

import math

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from indoorloc.fusion.gyrodometry import ThesisKFParams, steady_state_gain
from indoorloc.sensors.northstar import NorthstarParams
from indoorloc.teaching import widgets


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


# --- gyrodometry Q and R -------------------------------------------------------------------


def test_thesis_filter_takes_the_slip_from_the_gyro():
    run = widgets.gyrodometry_qr_run()
    drive = widgets.GyrodometryDrive()
    slip_deg = math.degrees(drive.slip_m / drive.wheelbase_m)  # 3.5 deg, all in odometry
    assert abs(math.degrees(run["odometry_rad"][-1])) > 0.9 * slip_deg
    # the filter keeps only (1 - gyro weight) of it, plus gyro and wheel noise
    assert abs(math.degrees(run["filter_rad"][-1])) < (1 - run["gyro_weight"]) * slip_deg + 0.3
    K, _ = steady_state_gain(drive.wheelbase_m, ThesisKFParams())
    assert run["gyro_weight"] == pytest.approx(K[2, 2], abs=1e-12)


def test_trusting_the_gyro_less_lets_the_slip_through():
    thesis = widgets.gyrodometry_qr_run(r_gyro=1e-5)
    noisy_gyro = widgets.gyrodometry_qr_run(r_gyro=1e-3)
    assert noisy_gyro["gyro_weight"] < 0.5 < thesis["gyro_weight"]
    assert abs(noisy_gyro["filter_rad"][-1]) > 3 * abs(thesis["filter_rad"][-1])


def test_gyrodometry_figure_draws_the_three_headings():
    fig = widgets.plot_gyrodometry_qr(1e-4, 1e-3)
    ax = fig.axes[0]
    lines = {line.get_label(): line for line in ax.get_lines()}
    assert {k for k in lines if not k.startswith("_")} == {"odometry", "gyro alone", "filter"}
    # the filter often follows the gyro: the gyro is drawn dashed over it, not hidden
    assert lines["gyro alone"].get_linestyle() == "--"
    run = widgets.gyrodometry_qr_run(1e-4, 1e-3)
    np.testing.assert_allclose(lines["filter"].get_ydata(), np.degrees(run["filter_rad"]))
    assert f"K[yaw, yaw] = {run['gyro_weight']:.2f}" in ax.get_title()


# --- Northstar distance -------------------------------------------------------------------


def test_northstar_errors_grow_with_distance_and_flips_appear_far_out():
    near = widgets.northstar_at_distance(0.5)
    far = widgets.northstar_at_distance(2.5)
    assert near["flip_share"] == 0.0 and near["missing"] == 0
    assert near["mean_error_m"] < 0.05  # the thesis: about 6 cm mean within 2 m
    assert far["mean_error_m"] > 4 * near["mean_error_m"]


def test_northstar_figure_plots_every_fix_in_centimetres():
    fig, ax = plt.subplots()
    assert widgets.plot_northstar_distance(2.5, ax=ax) is fig
    res = widgets.northstar_at_distance(2.5)
    right, flipped = ax.collections
    pts = np.vstack([right.get_offsets(), flipped.get_offsets()])
    assert len(pts) == len(res["error_xy_m"])
    np.testing.assert_allclose(
        np.sort(pts[:, 0]), np.sort(100 * res["error_xy_m"][:, 0]), rtol=0, atol=1e-9
    )
    assert len(flipped.get_offsets()) == round(res["flip_share"] * len(pts))


def test_a_higher_ceiling_moves_the_rise_outwards():
    low = widgets.plot_northstar_distance(2.0).axes[0].get_title()
    res_high = widgets.northstar_at_distance(2.0, NorthstarParams(ceiling_height_m=3.5))
    res_low = widgets.northstar_at_distance(2.0)
    assert res_high["mean_error_m"] < res_low["mean_error_m"]
    assert f"mean {100 * res_low['mean_error_m']:.1f} cm" in low


def test_negative_distance_is_refused():
    with pytest.raises(ValueError, match="distance_m"):
        widgets.northstar_at_distance(-1.0)


# --- controller gains ---------------------------------------------------------------------


def test_controller_paths_reach_the_goal_and_report_the_damping():
    res = widgets.controller_paths(1.8, 1.8, 1.0)
    assert res["damping_ratio"] == pytest.approx(0.5)
    for run in res["runs"]:
        assert run.final_distance_m < 5e-3
        assert abs(run.final_heading_error_rad) < math.radians(1.0)
    assert res["converged"] and res["time_s"] == pytest.approx(max(r.t_s[-1] for r in res["runs"]))


def test_a_slow_controller_is_reported_as_not_settled():
    res = widgets.controller_paths(0.6, 1.8, 0.25, t_max_s=30.0)
    # zeta = 3: the slow root of s^2 + k2 s + k1^2 k3 is -0.05 /s, so V needs minutes
    assert not res["converged"]
    assert "> 30 s" in widgets.plot_controller_gains(0.6, 1.8, 0.25).axes[0].get_title()


def test_controller_figure_draws_one_path_per_start():
    fig = widgets.plot_controller_gains(1.8, 1.8, 0.25)
    ax = fig.axes[0]
    paths = [line for line in ax.get_lines() if len(line.get_xdata()) > 1]
    assert len(paths) == len(widgets.CONTROLLER_STARTS)
    for line, start in zip(paths, widgets.CONTROLLER_STARTS, strict=True):
        assert (line.get_xdata()[0], line.get_ydata()[0]) == pytest.approx(start[:2])
        assert math.hypot(line.get_xdata()[-1], line.get_ydata()[-1]) < 5e-3
    assert "zeta = 1.00" in ax.get_title()


# --- live panels ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("make", "knobs"),
    [
        (widgets.interactive_gyrodometry_qr, ["log10_q_yaw", "log10_r_gyro", "r_wheel"]),
        (widgets.interactive_northstar_distance, ["distance_m", "ceiling_height_m"]),
        (widgets.interactive_controller_gains, ["k1", "k2", "k3"]),
    ],
)
def test_panels_have_their_knobs_and_close_their_figures(make, knobs):
    panel = make()
    assert [c.description for c in panel.children[:-1]] == knobs
    assert plt.get_fignums() == []  # the figure went to the panel's output, not the cell


def test_plots_write_nothing_to_stderr(capfd):
    widgets.plot_gyrodometry_qr()
    widgets.plot_northstar_distance(3.5)
    widgets.plot_controller_gains(0.5, 4.0, 2.0)
    assert capfd.readouterr().err == ""


def test_no_live_frontend_outside_a_kernel():
    assert widgets.live_frontend() is False
