"""Figures of the chapter "Speed from encoder pulses" (thesis Sec. 4.4-4.5, Fig. 20-25)."""

from __future__ import annotations

import numpy as np
from matplotlib.ticker import NullFormatter, ScalarFormatter

from ..estimators import speed as sp
from .figures import figure

__all__ = [
    "edge_estimates",
    "encoder_characterisation",
    "error_against_delay",
    "sampling_time_laws",
    "speed_sweep",
    "thesis_runs",
    "window_sweep",
]

_LAWS = ("nonlinear", "linear", "exponential")


def encoder_characterisation(ch: dict, rad_per_count: float):
    """Edge angle errors, interval spread, time-stamp rounding and lost edges of one encoder.

    ``ch`` is the output of ``experiments.speed_estimation.encoder_characterisation``.
    """
    fig, ax = figure(1, 4, size_in=(14.0, 3.4))
    ax[0].plot(np.degrees(ch["shaft_angle_rad"]), ch["angle_error_rad"] / rad_per_count, ".", ms=2)
    ax[0].set(xlabel="shaft angle (deg)", ylabel="edge angle error (pitch)")
    ax[1].hist(ch["interval_ratio"] - 1, bins=40)
    ax[1].set(xlabel="edge interval / pitch - 1", ylabel="edges")
    ax[2].hist(ch["capture_rounding_s"] * 1e9, bins=20)
    ax[2].set(xlabel="time stamp rounding (ns)", ylabel="edges")
    ax[3].plot(ch["rate_ratio"], ch["fraction_lost"], "o-")
    ax[3].set(xlabel="edge rate / max count rate", ylabel="fraction of edges lost")
    return fig


def sampling_time_laws(table_low, table_high, max_speed_rad_s: float = 350.0):
    """The sampling time each of Eq. 15-17 asks for against the speed estimate."""
    w = np.linspace(0, max_speed_rad_s, 200)
    fig, ax = figure(size_in=(7.5, 4.0))
    for name, table, style in (("low", table_low, "-"), ("high", table_high, "--")):
        ax.plot(
            w / sp.RPM,
            sp.sampling_time_exponential(w, table) * 1e3,
            "C0" + style,
            label=f"Eq. 15 ({name})",
        )
        ax.plot(
            w / sp.RPM,
            sp.sampling_time_linear(w, table) * 1e3,
            "C1" + style,
            label=f"Eq. 16 ({name})",
        )
        ax.axhline(table.k_nl_s * 1e3, color="C2", ls=style, label=f"Eq. 17 steady ({name})")
    for rpm in (1620, 2866):
        ax.axvline(rpm, color="grey", lw=0.8)
    ax.set_xlabel("speed estimate w (rpm)")
    ax.set_ylabel("sampling time $T_N$ (ms)")
    ax.legend(ncol=3, fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def thesis_runs(cases: dict):
    """Each adaptive law from switch-on, against the tachometer.

    ``cases`` maps "low"/"high" to ``experiments.speed_estimation.case`` results; the
    layout is that of the thesis's Fig. 20-25. The classical method is left out: its
    equally noisy trace would hide the law's or be hidden by it.
    """
    fig, axes = figure(2, 3, size_in=(12.0, 6.8), sharex=True)
    for row, name in enumerate(("low", "high")):
        c = cases[name]
        run = c["run"]
        gate = run.params.tachometer.gate_s
        for col, law in enumerate(_LAWS):
            ax = axes[row, col]
            t, w_l = c["estimates"][law]
            ax.plot(t, w_l / sp.RPM, "C0", lw=0.6, label=f"{law} law")
            ax.step(
                run.tach_gate_start_s + gate,
                run.tach_rpm,
                "k",
                where="pre",
                lw=1.2,
                label="tachometer",
            )
            ax.set_title(f"{law}, {name} speed ({run.voltage_v:.0f} V)", fontsize=10)
            ax.set_ylim(0, 1.25 * run.tach_rpm[-1])
            ax.legend(fontsize=7, loc="lower right")
            if col == 0:
                ax.set_ylabel("speed (rpm)")
            if row == 1:
                ax.set_xlabel("time (s)")
    return fig


def window_sweep(periods_s, errors: dict, table2: dict):
    """Classical error against window length, beside Table 2's bands, per speed.

    ``errors`` maps "low"/"high" to the mean |Eq. 18| (%) at each of ``periods_s``.
    """
    fig, axes = figure(1, 2, size_in=(11.0, 4.0), sharey=True)
    periods_ms = np.asarray(periods_s) * 1e3
    for ax, name in zip(axes, ("low", "high"), strict=True):
        ax.loglog(periods_ms, errors[name], "ko-", label="counts over a window T")
        for axis in (ax.xaxis, ax.yaxis):
            axis.set_major_formatter(ScalarFormatter())
            axis.set_minor_formatter(NullFormatter())
        for i, (est, (lo, hi)) in enumerate(table2[name].items()):
            ax.axhspan(lo, hi, color=f"C{i}", alpha=0.25, label=f"Table 2: {est}")
        ax.set_title(f"{name} speed")
        ax.set_xlabel("window T (ms)")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("mean |Eq. 18| (%)")
    axes[0].legend(fontsize=8)
    return fig


def edge_estimates(cases: dict, methods=("t_method", "mt_method", "least_squares", "kalman")):
    """0.3 s of each edge-timing estimator at steady speed, with the true speed."""
    fig, axes = figure(2, len(methods), size_in=(13.0, 6.2), sharex=True)
    for row, name in enumerate(("low", "high")):
        c = cases[name]
        run = c["run"]
        ref = float(np.mean(run.tach_rpm[run.tach_gate_start_s >= 1.0]))
        for col, est in enumerate(methods):
            ax = axes[row, col]
            t, w_e = c["estimates"][est]
            sel = (t >= 1.0) & (t < 1.3)
            ax.plot(t[sel], w_e[sel] / sp.RPM, "C0", lw=0.7, label="estimate")
            ax.plot(
                t[sel],
                run.true_speed_at(t[sel]) / sp.RPM,
                "C3",
                lw=0.5,
                alpha=0.7,
                label="true speed",
            )
            ax.axhline(ref, color="k", ls="--", lw=1.0, label="tachometer")
            span = 0.03 if est == "t_method" else 0.003
            ax.set_ylim(ref * (1 - span), ref * (1 + span))
            ax.set_title(f"{est}, {name} speed", fontsize=10)
            if row == 1:
                ax.set_xlabel("time (s)")
        axes[row, 0].set_ylabel("speed (rpm)")
    axes[0, 1].legend(fontsize=8)
    return fig


def error_against_delay(errors: dict, delays_s: dict, tradeoff: dict):
    """Mean error against delay of every estimator, with the two tunable families' curves.

    ``errors`` and ``delays_s`` map estimator names to the mean |Eq. 18| (%) and the ramp
    delay (s); ``tradeoff`` is ``experiments.speed_estimation.tradeoff``'s output.
    """
    fig, ax = figure(size_in=(7.5, 4.6))
    for est, err in errors.items():
        ax.loglog(delays_s[est] * 1e3, err, "o", label=est)
    for key, marker, what in (
        ("least_squares", "s", "least squares, n edges"),
        ("kalman", "^", "Kalman, q (rad²/s³)"),
    ):
        d = np.array([x[1] for x in tradeoff[key]]) * 1e3
        e = np.array([x[2] for x in tradeoff[key]])
        ax.loglog(d, e, "k" + marker + ":", mfc="none", lw=0.8, label=what)
        for param, di, ei in tradeoff[key]:
            ax.annotate(
                f"{param:g}", (di * 1e3, ei), fontsize=7, xytext=(3, 3), textcoords="offset points"
            )
    ax.axhline(0.1, color="grey", ls="--", lw=0.8, label="0.1 % target")
    ax.set_xlabel("delay (ms)")
    ax.set_ylabel("mean |Eq. 18| at 1620 rpm (%)")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(True, which="both", alpha=0.3)
    return fig


def speed_sweep(sweep: dict, estimators, table2: dict):
    """Mean error of every estimator from 1 V to 6 V, with Table 2's ranges as bars."""
    fig, ax = figure(size_in=(8.0, 5.2))
    for i, est in enumerate(estimators):
        ax.semilogy(sweep["rpm"], sweep["error_percent"][est], "o-", color=f"C{i}", ms=4, label=est)
    for i, est in enumerate(("classical", "linear", "nonlinear", "exponential")):
        for rpm, name in ((1620, "low"), (2866, "high")):
            lo, hi = table2[name][est]
            ax.plot([rpm + 25 * (i - 1.5)] * 2, [lo, hi], color=f"C{i}", lw=4, alpha=0.5)
    ax.set_xlabel("speed (rpm)")
    ax.set_ylabel("mean |Eq. 18| (%)")
    ax.set_title("bars: thesis Table 2 at 1620 and 2866 rpm", fontsize=9)
    ax.legend(fontsize=8, ncol=4, loc="upper center", bbox_to_anchor=(0.5, -0.15))
    ax.grid(True, which="both", alpha=0.3)
    return fig
