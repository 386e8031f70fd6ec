"""Figures of the chapter "A consistent filter, and the kidnapped robot".

Each takes results from :mod:`indoorloc.experiments.consistent_filter` (or an estimate)
and returns a matplotlib figure with labelled axes and units.
"""

from __future__ import annotations

import math

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

__all__ = ["bias_track", "kidnap_errors", "lab_trajectories", "nees_band", "particles"]


def nees_band(study: dict):
    """Run-averaged NEES against time with the chi-square band (:func:`nees_study`)."""
    lo, hi = study["band"]
    fig, ax = plt.subplots(figsize=(8, 3))
    ax.plot(study["t"], study["nees_avg"], lw=0.8, label="run-averaged NEES")
    ax.axhspan(lo, hi, color="C2", alpha=0.2, label="95 % band")
    ax.axhline(3, color="k", lw=0.6, ls="--", label="3 (consistent)")
    ax.set(xlabel="time (s)", ylabel="NEES (dimensionless)")
    ax.legend(loc="upper right")
    fig.tight_layout()
    return fig


def bias_track(bias: pd.DataFrame, true_bias_rad_s: float):
    """The filter's gyro-bias estimate with +-2 sd (columns t, bias, sd in rad/s)."""
    fig, ax = plt.subplots(figsize=(8, 2.6))
    lo, hi = np.degrees(bias.bias - 2 * bias.sd), np.degrees(bias.bias + 2 * bias.sd)
    ax.fill_between(bias.t, lo, hi, alpha=0.3, label="+-2 sd")
    ax.plot(bias.t, np.degrees(bias.bias), label="estimate")
    ax.axhline(math.degrees(true_bias_rad_s), color="k", ls="--", label="true bias")
    ax.set(xlabel="time (s)", ylabel="gyro bias (deg/s)", ylim=(-0.6, 1.2))
    ax.legend(loc="upper right")
    fig.tight_layout()
    return fig


def lab_trajectories(ground_truth: pd.DataFrame, estimates: dict[str, pd.DataFrame]):
    """Truth and a few estimates of one simulated run, in the room (m)."""
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.plot(ground_truth.x, ground_truth.y, "k", lw=2.5, alpha=0.4, label="truth")
    for (name, e), ls in zip(estimates.items(), ("-", "--", "-.", ":", "-"), strict=False):
        ax.plot(e.x, e.y, lw=0.9, ls=ls, label=name)
    ax.set_aspect("equal")
    ax.set(xlabel="x (m)", ylabel="y (m)")
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    return fig


def kidnap_errors(runs: dict, kidnap_at_s: float):
    """Position error against time of each run of a kidnap study (log scale, m)."""
    fig, ax = plt.subplots(figsize=(8, 3))
    for (name, r), ls in zip(runs.items(), ("-", "--", "-.", ":", "-", "--"), strict=False):
        ax.semilogy(r["t"], np.maximum(r["error_m"], 1e-3), lw=0.9, ls=ls, label=name)
    ax.axvline(kidnap_at_s, color="k", lw=0.6)
    ax.set(xlabel="time (s)", ylabel="position error (m)")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return fig


def particles(snaps: dict, ground_truth: pd.DataFrame, landmarks: pd.DataFrame):
    """Particle clouds at a few times, the true pose (star) and the landmarks (squares)."""
    fig, axes = plt.subplots(1, len(snaps), figsize=(3 * len(snaps), 3.2), sharey=True)
    for ax, (t, parts) in zip(np.atleast_1d(axes), snaps.items(), strict=True):
        ax.plot(parts[:, 0], parts[:, 1], ".", ms=1.5, alpha=0.4)
        k = int(np.searchsorted(ground_truth.t, t))
        ax.plot(ground_truth.x.iloc[k], ground_truth.y.iloc[k], "r*", ms=14, mfc="none")
        ax.plot(landmarks.x, landmarks.y, "ks")
        ax.set_title(f"t = {t:g} s")
        ax.set_aspect("equal")
        ax.set(xlim=(-0.7, 3.7), xlabel="x (m)")
    np.atleast_1d(axes)[0].set_ylabel("y (m)")
    fig.tight_layout()
    return fig
