"""Figures with a knob: a plot of the knob values, and a live panel to turn them.

Each figure comes in three parts: a function that computes what the figure shows (tested
on its numbers), a plotting function of the knob values that draws it on a given axes
(the book's static figures call it for a few settings side by side), and an
``interactive_<x>()`` that returns an ``ipywidgets.interactive`` panel (sliders and the
figure) for a live Jupyter kernel (ipywidgets is imported only there). A chapter builds
the panel only when :func:`live_frontend` says a person is at the keyboard, so the
book's build creates no widget (no widget state and no widget JavaScript in its pages).

- :func:`plot_gyrodometry_qr`: Q and R of the thesis's gyrodometry filter (Sec. 4.6.1)
  on a drive with a wheel slip;
- :func:`plot_northstar_distance`: Northstar's fixes at a chosen distance from the
  projector (the error model of chapter Sensors);
- :func:`plot_controller_gains`: paths of the go-to-pose controller (Eq. 25-26) with
  gains k1, k2, k3.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import matplotlib.pyplot as plt
import numpy as np

from ..fusion.gyrodometry import ThesisKFParams, ThesisRateFilter, steady_state_gain
from ..geometry import angle_diff
from ..navigation.controller import ControllerParams
from ..navigation.unicycle import simulate_continuous
from ..robot import PIONEER_3DX
from ..sensors.northstar import Northstar, NorthstarParams, Projector

__all__ = [
    "GyrodometryDrive",
    "controller_paths",
    "gyrodometry_qr_run",
    "interactive_controller_gains",
    "interactive_gyrodometry_qr",
    "interactive_northstar_distance",
    "live_frontend",
    "northstar_at_distance",
    "plot_controller_gains",
    "plot_gyrodometry_qr",
    "plot_northstar_distance",
]


# --- gyrodometry: Q and R --------------------------------------------------------------


@dataclass(frozen=True)
class GyrodometryDrive:
    """The drive the Q/R figure filters: an L-shaped path at 10 Hz with one wheel slip."""

    rate_hz: float = 10.0
    """Filter cycles per second (the P3-DX's wheel-speed rate)."""
    duration_s: float = 20.0
    """Long enough for a straight, a 90 deg turn, a straight."""
    speed_m_s: float = 0.2
    """Forward speed (the thesis's runs are 0.1-0.3 m/s)."""
    turn_rate_rad_s: float = 0.5
    """Yaw rate in the turn, which starts at 5 s and lasts pi / 2 / this."""
    wheelbase_m: float = PIONEER_3DX.wheelbase_m
    """Effective wheelbase D eps the filter's A uses (the P3-DX's nominal)."""
    wheel_noise_m_s: float = 0.001
    """Std of a wheel speed reading: sqrt(R_wheel) of the thesis's R, about 1 mm/s."""
    gyro_noise_rad_s: float = math.radians(0.05) * math.sqrt(10.0)
    """Std of one 10 Hz gyro sample: ADXRS150's 0.05 deg/s/sqrt(Hz)."""
    slip_t_s: float = 14.0
    """When the left wheel slips (a bump): its encoder reports ``slip_m`` extra travel."""
    slip_m: float = 0.02
    """Extra travel of the slipping wheel's reading, in one cycle."""


def gyrodometry_qr_run(
    q_yaw: float = 1e-4,
    r_gyro: float = 1e-5,
    r_wheel: float = 0.952,
    drive: GyrodometryDrive = GyrodometryDrive(),
    seed: int = 0,
) -> dict:
    """Run the thesis's rate filter with Q33 = ``q_yaw``, R33 = ``r_gyro`` and both wheel
    entries of R = ``r_wheel`` (the filter's units, :class:`ThesisKFParams`) on ``drive``.

    Returns the time, the heading errors (rad) of odometry, of the gyro integrated alone
    and of the filter, and the filter's steady-state gyro weight ``K[yaw, yaw]``.
    """
    n = round(drive.duration_s * drive.rate_hz)
    dt = 1.0 / drive.rate_hz
    t = np.arange(1, n + 1) * dt
    turn_end = 5.0 + 0.5 * math.pi / drive.turn_rate_rad_s
    w_true = np.where((t > 5.0) & (t <= turn_end), drive.turn_rate_rad_s, 0.0)
    half = 0.5 * drive.wheelbase_m * w_true
    rng = np.random.default_rng(seed)
    v_l = drive.speed_m_s - half + drive.wheel_noise_m_s * rng.standard_normal(n)
    v_r = drive.speed_m_s + half + drive.wheel_noise_m_s * rng.standard_normal(n)
    v_l[round(drive.slip_t_s * drive.rate_hz)] += drive.slip_m / dt
    gyro = w_true + drive.gyro_noise_rad_s * rng.standard_normal(n)
    q = ThesisKFParams().q_diag
    params = ThesisKFParams(q_diag=(q[0], q[1], q_yaw), r_diag=(r_wheel, r_wheel, r_gyro))
    kf = ThesisRateFilter(drive.wheelbase_m, params)
    w_kf = np.array([kf.step(a, b, g)[1] for a, b, g in zip(v_l, v_r, gyro, strict=True)])
    truth = np.cumsum(w_true) * dt
    return {
        "t_s": t,
        "odometry_rad": np.cumsum((v_r - v_l) / drive.wheelbase_m) * dt - truth,
        "gyro_rad": np.cumsum(gyro) * dt - truth,
        "filter_rad": np.cumsum(w_kf) * dt - truth,
        "gyro_weight": float(steady_state_gain(drive.wheelbase_m, params)[0][2, 2]),
        "slip_t_s": drive.slip_t_s,
    }


def plot_gyrodometry_qr(q_yaw=1e-4, r_gyro=1e-5, r_wheel=0.952, ax=None, seed: int = 0):
    """Heading errors of odometry, the gyro alone and the filter over the drive."""
    fig, ax = _figure(ax, (6.0, 3.6))
    run = gyrodometry_qr_run(q_yaw, r_gyro, r_wheel, seed=seed)
    t = run["t_s"]
    # The filter often follows the gyro: wide underneath, the gyro dashed on top.
    ax.plot(t, np.degrees(run["filter_rad"]), color="C0", lw=3, alpha=0.6, label="filter")
    ax.plot(t, np.degrees(run["odometry_rad"]), color="C1", label="odometry")
    ax.plot(t, np.degrees(run["gyro_rad"]), color="C2", ls="--", label="gyro alone")
    ax.axvline(run["slip_t_s"], color="0.6", ls=":", lw=1)
    ax.set(
        xlabel="t (s)",
        ylabel="heading error (deg)",
        title=(
            f"Q33 = {q_yaw:.0e}, R33 = {r_gyro:.0e}: "
            f"K[yaw, yaw] = {run['gyro_weight']:.2f}, "
            f"end {np.degrees(run['filter_rad'][-1]):+.2f} deg"
        ),
    )
    ax.title.set_fontsize(9)
    ax.legend(fontsize=8, loc="upper left")
    return fig


def interactive_gyrodometry_qr():
    """Sliders for log10 Q33, log10 R33 and R of the wheels; redraws the figure."""
    import ipywidgets as w

    def show(log10_q_yaw, log10_r_gyro, r_wheel):
        _show(plot_gyrodometry_qr(10.0**log10_q_yaw, 10.0**log10_r_gyro, r_wheel))

    return w.interactive(
        show,
        log10_q_yaw=w.FloatSlider(value=-4.0, min=-7.0, max=-1.0, step=0.5),
        log10_r_gyro=w.FloatSlider(value=-5.0, min=-7.0, max=-1.0, step=0.5),
        r_wheel=w.FloatLogSlider(value=0.952, base=10, min=-2, max=2, step=0.25),
    )


# --- Northstar: distance from the projector --------------------------------------------


def northstar_at_distance(
    distance_m: float,
    params: NorthstarParams | None = None,
    n_bearings: int = 8,
    seconds_each: float = 3.0,
    seed: int = 0,
) -> dict:
    """Raw fixes of a still detector at ``distance_m`` from the origin, at ``n_bearings``
    bearings (``seconds_each`` at each), one installation drawn from ``seed``; ``params``
    defaults to :class:`NorthstarParams`.

    Returns the position errors (m, (K, 2)), the heading errors (rad, (K,)), the mean
    position error and the share of fixes whose heading is off by more than 90 deg (a
    flipped sign), and how many frames gave no fix.
    """
    if not distance_m >= 0:
        raise ValueError(f"distance_m must be >= 0, got {distance_m}")
    params = params or NorthstarParams()
    bearing = 2.0 * np.pi * np.arange(n_bearings) / n_bearings
    per = max(1, round(seconds_each * params.rate_hz))
    b = np.repeat(bearing, per)
    heading = np.repeat(np.linspace(-2.5, 2.5, n_bearings), per)  # not only theta = 0
    truth = np.column_stack([distance_m * np.cos(b), distance_m * np.sin(b), heading])
    t = np.arange(b.size) / params.rate_hz
    ns = Northstar(params, [Projector(0, (0.0, 0.0, 0.0))], np.random.default_rng(seed))
    fixes = ns.measure(t, truth)
    idx = np.rint((fixes["t"].to_numpy() - params.latency_s) * params.rate_hz).astype(int)
    err_xy = fixes[["x", "y"]].to_numpy() - truth[idx, :2]
    err_th = angle_diff(fixes["theta"].to_numpy(), truth[idx, 2])
    return {
        "error_xy_m": err_xy,
        "error_theta_rad": err_th,
        "mean_error_m": float(np.hypot(*err_xy.T).mean()) if len(err_xy) else math.nan,
        "flip_share": float(np.mean(np.abs(err_th) > np.pi / 2)) if len(err_th) else math.nan,
        "missing": int(b.size - len(fixes)),
    }


def plot_northstar_distance(distance_m=1.0, ceiling_height_m=None, ax=None, seed: int = 0):
    """Scatter of the fixes' position errors (cm) at one distance; flips in the title."""
    fig, ax = _figure(ax, (4.2, 4.2))
    params = NorthstarParams()
    if ceiling_height_m is not None:
        params = replace(params, ceiling_height_m=ceiling_height_m)
    res = northstar_at_distance(distance_m, params, seed=seed)
    e = 100.0 * res["error_xy_m"]
    flipped = np.abs(res["error_theta_rad"]) > np.pi / 2
    ax.scatter(e[~flipped, 0], e[~flipped, 1], s=6, color="C0", label="heading right")
    ax.scatter(e[flipped, 0], e[flipped, 1], s=10, color="C3", marker="x", label="heading flipped")
    lim = 60.0
    ax.set(
        xlim=(-lim, lim),
        ylim=(-lim, lim),
        aspect="equal",
        xlabel="x error (cm)",
        ylabel="y error (cm)",
        title=(
            f"{distance_m:.1f} m: mean {100 * res['mean_error_m']:.1f} cm, "
            f"flipped {100 * res['flip_share']:.0f} %"
        ),
    )
    ax.title.set_fontsize(9)
    ax.legend(fontsize=7, loc="lower right")
    return fig


def interactive_northstar_distance():
    """Sliders for the detector's distance from the projector and the ceiling height."""
    import ipywidgets as w

    def show(distance_m, ceiling_height_m):
        _show(plot_northstar_distance(distance_m, ceiling_height_m))

    return w.interactive(
        show,
        distance_m=w.FloatSlider(value=1.0, min=0.0, max=3.5, step=0.25),
        ceiling_height_m=w.FloatSlider(value=NorthstarParams().ceiling_height_m, min=2.0,
                                       max=4.0, step=0.1),
    )  # fmt: skip


# --- the go-to-pose controller: gains ----------------------------------------------------

CONTROLLER_STARTS = (
    (-1.0, 0.0, 0.0),
    (-0.7, 0.7, -math.pi / 2),
    (0.0, 1.0, math.pi),
    (0.7, 0.7, math.pi / 2),
    (0.0, -1.0, 0.0),
)
"""Start poses 1 m from the goal (the origin, facing +x), in several headings."""


def controller_paths(k1=1.8, k2=1.8, k3=0.25, starts=CONTROLLER_STARTS, t_max_s=30.0):
    """Unsaturated closed-loop runs (Eq. 25-26) from ``starts`` to the origin facing +x.

    Returns the trajectories, the damping ratio of the angles near the goal,
    ``k2 / (2 k1 sqrt(k3))``, the longest time to converge (V below 1e-5, the stopping
    rule of :func:`simulate_continuous`) and whether every run got there by ``t_max_s``.
    """
    params = ControllerParams(k1=k1, k2=k2, k3=k3)
    runs = [simulate_continuous(s, (0.0, 0.0, 0.0), params, t_max_s=t_max_s) for s in starts]
    return {
        "runs": runs,
        "damping_ratio": k2 / (2.0 * k1 * math.sqrt(k3)),
        "time_s": max(float(r.t_s[-1]) for r in runs),
        "converged": all(float(r.t_s[-1]) < t_max_s for r in runs),
    }


def plot_controller_gains(k1=1.8, k2=1.8, k3=0.25, ax=None):
    """Paths from five starts to the goal, with the damping ratio and time in the title."""
    fig, ax = _figure(ax, (4.4, 4.4))
    res = controller_paths(k1, k2, k3)
    for i, run in enumerate(res["runs"]):
        p = run.poses
        ax.plot(p[:, 0], p[:, 1], color=f"C{i}", lw=1.5)
        ax.plot(*p[0, :2], "o", color=f"C{i}", ms=4)
        ax.annotate("", p[0, :2] + 0.2 * np.array([math.cos(p[0, 2]), math.sin(p[0, 2])]),
                    p[0, :2], arrowprops={"arrowstyle": "->", "color": f"C{i}"})  # fmt: skip
    ax.plot(0.0, 0.0, "k*", ms=10)
    ax.set(
        xlim=(-1.4, 1.4),
        ylim=(-1.4, 1.4),
        aspect="equal",
        xlabel="x (m)",
        ylabel="y (m)",
        title=(
            f"k1 = {k1:g}, k2 = {k2:g}, k3 = {k3:g}: zeta = {res['damping_ratio']:.2f}, "
            + (f"{res['time_s']:.1f} s" if res["converged"] else f"> {res['time_s']:.0f} s")
        ),
    )
    ax.title.set_fontsize(9)
    return fig


def interactive_controller_gains():
    """Sliders for k1, k2 and k3; redraws the paths."""
    import ipywidgets as w

    d = ControllerParams()
    return w.interactive(
        lambda k1, k2, k3: _show(plot_controller_gains(k1, k2, k3)),
        k1=w.FloatSlider(value=d.k1, min=0.2, max=4.0, step=0.2),
        k2=w.FloatSlider(value=d.k2, min=0.2, max=6.0, step=0.2),
        k3=w.FloatSlider(value=d.k3, min=0.05, max=2.0, step=0.05),
    )


# --- plumbing ------------------------------------------------------------------------------


def live_frontend() -> bool:
    """True in a Jupyter kernel whose frontend takes keyboard input (JupyterLab, Notebook,
    VS Code: their execute requests allow stdin); False in plain Python and under
    nbclient, which runs the book's chapters with stdin disabled.

    ipykernel keeps the current request's flag in ``kernel._allow_stdin``; it has no
    public accessor, and asking with ``input()`` would block a live session.
    """
    try:
        from IPython import get_ipython
    except ImportError:
        return False
    kernel = getattr(get_ipython(), "kernel", None)
    return bool(getattr(kernel, "_allow_stdin", False))


def _figure(ax, size):
    if ax is None:
        fig, ax = plt.subplots(figsize=size)
        return fig, ax
    return ax.figure, ax


def _show(fig) -> None:
    """Display inside the panel's output, then close: the cell must not show it twice."""
    from IPython.display import display

    display(fig)
    plt.close(fig)
