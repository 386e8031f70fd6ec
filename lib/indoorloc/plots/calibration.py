"""Figures and text of the chapter "Calibrating odometry and the gyroscope"."""

from __future__ import annotations

import math

import numpy as np

from .figures import figure

__all__ = ["allan_and_standing_time", "epsilon_fit", "real_allan", "real_gyro_text", "umbmark"]


def umbmark(study):
    """UMBmark return errors before and after both corrections, with each cluster's centre.

    ``study`` is ``experiments.calibration.odometry_study``'s result.
    """
    fig, axes = figure(1, 3, size_in=(12.5, 4.6))
    panels = [
        ("before calibration", study.before_cw, study.before_ccw),
        ("after: UMBmark formulas", study.after_linear_cw, study.after_linear_ccw),
        ("after: exact square fit", study.after_cw, study.after_ccw),
    ]
    for ax, (title, cw, ccw) in zip(axes, panels, strict=True):
        for pts, colour, label in ((cw, "tab:blue", "cw"), (ccw, "tab:red", "ccw")):
            ax.plot(*(1e3 * pts.T), "o", color=colour, alpha=0.6, label=f"{label} runs")
            ax.plot(
                *(1e3 * pts.mean(axis=0)),
                "x",
                color=colour,
                ms=12,
                mew=3,
                label=f"{label} centre of gravity",
            )
        ax.plot(0, 0, "k+", ms=14, label="start")
        emax = 1e3 * max(np.hypot(*cw.mean(axis=0)), np.hypot(*ccw.mean(axis=0)))
        ax.set_title(f"{title}\n$E_{{max,syst}}$ = {emax:.0f} mm", fontsize=10)
        ax.set_xlabel("x return error (mm)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("y return error (mm)")
    axes[0].legend(fontsize=7)
    return fig


def epsilon_fit(odo_turns_deg, protractor_deg, epsilon: float):
    """Protractor against odometry for the ten turns, the fitted line and its residuals."""
    fig, (ax1, ax2) = figure(1, 2, size_in=(10.0, 3.8))
    odo, ref = np.asarray(odo_turns_deg), np.asarray(protractor_deg)
    line = np.array([-400.0, 400.0])
    ax1.plot(line, line, ":", color="grey", label="ε = 1")
    ax1.plot(line, line / epsilon, "-", label=f"fit: ε = {epsilon:.4f}")
    ax1.plot(odo, ref, "o", label="ten turns")
    ax1.set_xlabel("odometry turn with ε = 1 (deg)")
    ax1.set_ylabel("protractor (deg)")
    ax1.legend(fontsize=8)
    ax2.axhline(0, color="grey", lw=0.8)
    ax2.plot(odo, ref - odo / epsilon, "o")
    ax2.set_xlabel("odometry turn with ε = 1 (deg)")
    ax2.set_ylabel("protractor − fit (deg)")
    return fig


def allan_and_standing_time(gs, standing_time_s: float, accuracy_deg_s: float = 0.02):
    """Allan deviation of a gyro at rest with its fit, and the running-mean bias error.

    ``gs`` is ``experiments.calibration.gyro_study``'s result; ``standing_time_s`` the
    time after which three standard errors fall under ``accuracy_deg_s``.
    """
    fig, (ax1, ax2) = figure(1, 2, size_in=(11.0, 4.2))
    ax1.loglog(gs.tau_s, np.degrees(gs.adev_rad_s), "o", ms=3, label="simulated gyro, 2 h at rest")
    ax1.loglog(gs.tau_s, np.degrees(gs.noise.adev(gs.tau_s)), "-", label=r"fitted $N/\sqrt{\tau}$")
    ax1.axhline(accuracy_deg_s / 3, color="grey", ls="--", label=f"{accuracy_deg_s:g} deg/s / 3")
    ax1.axvline(standing_time_s, color="grey", ls=":", label="standing time needed")
    ax1.set_xlabel(r"averaging time $\tau$ (s)")
    ax1.set_ylabel("Allan deviation (deg/s)")
    ax1.legend(fontsize=8)
    t, w = gs.t_rest_s, gs.omega_rest
    running = np.cumsum(w) / np.arange(1, w.size + 1)
    sigma = gs.noise.arw_rad_s_sqrt_hz / np.sqrt(t + t[1])
    ax2.plot(t, np.degrees(running - gs.true_bias_rad_s), label="running mean − true bias")
    ax2.fill_between(
        t, -3 * np.degrees(sigma), 3 * np.degrees(sigma), alpha=0.2, label=r"$\pm 3 N/\sqrt{T}$"
    )
    for s in (1, -1):
        ax2.axhline(
            s * accuracy_deg_s,
            color="grey",
            ls="--",
            label=f"± {accuracy_deg_s:g} deg/s" if s == 1 else None,
        )
    ax2.set_xlabel("time standing still T (s)")
    ax2.set_ylabel("bias error (deg/s)")
    ax2.set_ylim(-0.08, 0.08)
    ax2.legend(fontsize=8)
    return fig


def real_allan(curves: dict):
    """Allan deviation of the longest still stretch of real logs, beside white noise.

    ``curves`` maps a log's name to ``calibration.realdata.still_allan_deviation``'s
    ``(tau_s, adev_rad_s, white_rad_s)``.
    """
    fig, ax = figure(size_in=(6.5, 4.2))
    for i, (name, (tau, adev, white)) in enumerate(curves.items()):
        ax.loglog(tau, np.degrees(adev), "o-", ms=3, color=f"C{i}", label=name)
        ax.loglog(tau, np.degrees(white), ":", color=f"C{i}")
    ax.plot([], [], "k:", label="white noise of the same scatter")
    ax.set_xlabel(r"averaging time $\tau$ (s)")
    ax.set_ylabel("Allan deviation (deg/s)")
    ax.legend(fontsize=8)
    return fig


def real_gyro_text(real, stand_still_time_s) -> str:
    """The paragraph on the real gyros, every number from ``real`` (a Markdown string).

    ``real`` is ``calibration.realdata.real_gyro_bias``'s table; ``stand_still_time_s``
    a function of the worst UCSD stretch's Allan deviation at 1 s (rad/s) giving the
    time at rest for 0.02 deg/s at three standard errors.
    """
    ucsd = real[real["log"].str.startswith("ucsd")]
    excess = ucsd["adev_1s_deg_s"] / (ucsd["noise_deg_s"] / np.sqrt(ucsd["rate_hz"]))
    husky = real[real["log"] == "rl-test1"].iloc[0]
    jackal_still = bool((real.loc[real["log"] == "rl-test2", "duration_s"] > 0).any())
    t_real = stand_still_time_s(math.radians(ucsd["adev_1s_deg_s"].max()))
    ends = ucsd.groupby("log")  # the stretch at the start and the one at the end of a run
    gap = ends["bias_deg_s"].agg(lambda b: abs(b.iloc[0] - b.iloc[-1]))
    white_se = ends["std_deg_s"].agg(lambda s: math.hypot(s.iloc[0], s.iloc[-1]))
    adev_se = ends["std_adev_deg_s"].agg(lambda s: math.hypot(s.iloc[0], s.iloc[-1]))
    jackal = (
        "The Jackal stood still too."
        if jackal_still
        else "The Jackal's bag never stands still, so its gyro cannot be calibrated this way "
        "at all; a filter that estimates the bias online can."
    )
    return (
        f"On the UCSD robot's IMU the bias is {ucsd['bias_deg_s'].abs().min():.3f} to "
        f"{ucsd['bias_deg_s'].abs().max():.3f} deg/s over {len(ucsd)} still stretches of "
        f"{ucsd['duration_s'].min():.0f}-{ucsd['duration_s'].max():.0f} s, far below the "
        "0.3 deg/s of the thesis's gyro. The stretches at the start and the end of a run "
        "differ by more than two white-noise standard errors in "
        f"{int((gap > 2 * white_se).sum())} of {len(gap)} runs, but by more than two "
        f"Allan-based standard errors in {int((gap > 2 * adev_se).sum())} of them. "
        f"The Allan deviation at 1 s says why: it is {excess.min():.1f} to {excess.max():.1f} "
        "times what white noise of the same sample scatter would give. The noise is "
        "correlated over a fraction of a second (vibration, the IMU's own filtering), so "
        "σ/√n understates the error; the Allan deviation at 1 s over the root of the "
        "stretch's seconds is the better guide. Read that way, this IMU needs about "
        f"{t_real:.0f} s at rest for a bias within 0.02 deg/s at three standard errors, "
        "several times the stretches the runs give. The Husky stood still once, for "
        f"{husky['duration_s']:.1f} s: {husky['bias_deg_s']:.4f} ± "
        f"{husky['std_adev_deg_s']:.4f} deg/s. {jackal}"
    )
