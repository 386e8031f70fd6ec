"""Figures and tables of the chapter "Filtering, from Bayes to particles"."""

from __future__ import annotations

import math

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.patches import Ellipse
from matplotlib.ticker import NullFormatter, ScalarFormatter
from scipy.stats import chi2

__all__ = [
    "bayes_grid",
    "consistency",
    "ekf_track",
    "grid_and_kalman",
    "kidnap",
    "particle_ambiguity",
    "prior_through_motion",
    "scores_table",
    "tyre_scale",
]


def _close(fig):
    """Keep a figure from also being drawn by the inline backend (it is glued)."""
    plt.close(fig)
    return fig


def _ellipse(ax, mean, cov, n_std=2.0, **kw):
    """The n_std-sigma ellipse of a 2-D Gaussian."""
    vals, vecs = np.linalg.eigh(np.asarray(cov)[:2, :2])
    vals = np.maximum(vals, 0.0)
    angle = math.degrees(math.atan2(vecs[1, 1], vecs[0, 1]))
    w, h = 2.0 * n_std * np.sqrt(vals[::-1])
    ax.add_patch(Ellipse(tuple(mean[:2]), w, h, angle=angle, fill=False, **kw))


def bayes_grid(run, grid: dict, early_step: int = 40):
    """(a) the belief at the start and after ``early_step`` predictions; (b) the first
    fix: prior, likelihood and posterior."""
    c = run.corridor
    cells = grid["cells_m"]
    k = int(np.flatnonzero(np.isfinite(run.fix_m))[0])
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.2))
    dens = 1.0 / c.cell_m  # probability per cell -> density per metre
    a.plot(cells, grid["posterior"][0] * dens, label="start (t = 0 s)")
    a.plot(cells, grid["posterior"][early_step] * dens, label=f"t = {run.t_s[early_step]:.0f} s")
    a.axvline(c.projector_m, color="0.5", lw=0.8, ls=":", label="projector")
    a.set_xlim(0, c.length_m)
    a.set_xlabel("position along the corridor (m)")
    a.set_ylabel("belief (1/m)")
    a.set_title("(a) predictions: shift and blur", fontsize=10)
    a.legend(loc="upper right", fontsize=8)
    lik = np.exp(-0.5 * (cells - run.fix_m[k]) ** 2 / c.fix_std_m**2)
    lik /= lik.sum()
    lo, hi = run.fix_m[k] - 1.0, run.fix_m[k] + 1.0
    b.plot(cells, grid["prior"][k] * dens, label="prior (predicted)")
    b.plot(cells, lik * dens, ls="--", label="likelihood of the fix")
    b.plot(cells, grid["posterior"][k] * dens, lw=2, alpha=0.6, label="posterior")
    b.axvline(run.x_true_m[k], color="k", lw=0.8, label="true position")
    b.set_xlim(lo, hi)
    b.set_xlabel("position along the corridor (m)")
    b.set_ylabel("belief (1/m)")
    b.set_title(f"(b) the first fix, t = {run.t_s[k]:.0f} s", fontsize=10)
    b.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    return _close(fig)


def grid_and_kalman(run, grid: dict, kf: dict):
    """The grid filter and the Kalman filter over the run: standard deviation, error
    against the truth, and the Kalman gain at each fix."""
    t = run.t_s
    fix = np.isfinite(run.fix_m)
    fig, (a, b, g) = plt.subplots(3, 1, figsize=(8, 6), sharex=True)
    a.semilogy(t, 100 * grid["std_m"], label="grid")
    a.semilogy(t, 100 * kf["std_m"], ls="--", label="Kalman filter")
    a.set_yticks([2, 5, 10, 20, 30])
    a.yaxis.set_major_formatter(ScalarFormatter())
    a.yaxis.set_minor_formatter(NullFormatter())
    a.set_ylabel("standard deviation (cm)")
    a.legend(loc="upper right", fontsize=8)
    b.plot(t, 100 * (grid["mean_m"] - run.x_true_m), label="grid")
    b.plot(t, 100 * (kf["mean_m"] - run.x_true_m), ls="--", label="Kalman filter")
    b.axhline(0, color="k", lw=0.6)
    b.set_ylabel("mean - truth (cm)")
    b.legend(loc="lower right", fontsize=8)
    g.plot(t[fix], kf["gain"][fix], "o", ms=3, color="C1")
    g.set_ylabel("Kalman gain K (-)")
    g.set_xlabel("time (s)")
    g.set_ylim(0, 1.05)
    for ax in (a, b, g):
        ax.axvspan(t[fix][0], t[fix][-1], color="0.9", zorder=0)
    fig.tight_layout()
    return _close(fig)


def tyre_scale(run, kf1: dict, kf2: dict, true_scale: float):
    """The position filter alone against position and tyre scale, on tyres that roll
    short: errors with their 2 sd, and the scale's estimate."""
    t = run.t_s
    fix = np.isfinite(run.fix_m)
    fig, (a, b) = plt.subplots(2, 1, figsize=(8, 4.6), sharex=True)
    for mean, std, name, col, ls in (  # the dashed line last: it runs under the solid one
        (kf2["mean"][:, 0], kf2["std"][:, 0], "position and tyre scale", "C1", "-"),
        (kf1["mean_m"], kf1["std_m"], "position only", "C0", "--"),
    ):
        e = 100 * (mean - run.x_true_m)
        a.plot(t, e, color=col, ls=ls, label=f"{name}: mean - truth")
        a.fill_between(t, e - 200 * std, e + 200 * std, color=col, alpha=0.15)
    a.axhline(0, color="k", lw=0.6)
    a.set_ylabel("error (cm)")
    a.legend(loc="upper left", fontsize=8)
    c, sc = kf2["mean"][:, 1], kf2["std"][:, 1]
    b.plot(t, c, color="C1", label="estimated scale c")
    b.fill_between(t, c - 2 * sc, c + 2 * sc, color="C1", alpha=0.15, label="2 sd")
    b.axhline(true_scale, color="k", ls="--", lw=0.8, label="true scale")
    b.set_ylabel("tyre scale c (-)")
    b.set_xlabel("time (s)")
    b.legend(loc="upper right", fontsize=8)
    for ax in (a, b):
        ax.axvspan(t[fix][0], t[fix][-1], color="0.9", zorder=0)
    fig.tight_layout()
    return _close(fig)


def ekf_track(log, estimates: dict[str, pd.DataFrame], every_s: float = 4.0,
              floor=((-0.7, 3.7), (-0.7, 3.7))):  # fmt: skip
    """Plan view: the true path, the beacon fixes, the landmarks, and each estimate
    with its 2 sd position ellipses every ``every_s`` (the first estimate dashed)."""
    fig, ax = plt.subplots(figsize=(6.5, 5.5))
    gt = log.ground_truth
    if log.beacon is not None:
        ax.plot(log.beacon.x, log.beacon.y, ".", ms=2, color="0.7", label="Northstar fixes")
    ax.plot(gt.x, gt.y, "k", lw=1.5, label="truth")
    for j, (name, est) in enumerate(estimates.items()):
        col, ls = f"C{j}", "--" if j == 0 else "-"
        ax.plot(est.x, est.y, color=col, ls=ls, lw=1, label=name)
        t_next = est.t.iloc[0]
        for row in est.itertuples():
            if row.t >= t_next:
                cov = np.array([[row.cov_xx, row.cov_xy], [row.cov_xy, row.cov_yy]])
                _ellipse(ax, (row.x, row.y), cov, color=col, ls=ls, lw=0.8)
                t_next = row.t + every_s
    if log.landmarks is not None:
        lm = log.landmarks
        ax.plot(lm.x, lm.y, "^", color="C2", ms=8, label="wall reflectors")
    ax.set_xlim(*floor[0])
    ax.set_ylim(*floor[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="upper left", fontsize=8, framealpha=0.9)
    fig.tight_layout()
    return _close(fig)


def prior_through_motion(res: dict):
    """Samples of the prior moved one step, with the 2 sd ellipses of the samples, the
    EKF's linearisation and the UKF's sigma points."""
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    s = res["samples"]
    ax.plot(s[:, 0], s[:, 1], ".", ms=1.5, color="0.65", label="samples of the prior, moved")
    for key, col, ls, name in (
        ("samples", "k", "-", "samples"),
        ("ekf", "C3", "--", "EKF (linearised)"),
        ("ukf", "C0", "-.", "UKF (sigma points)"),
    ):
        m, P = res[f"{key}_mean"], res[f"{key}_cov"]
        _ellipse(ax, m, P, color=col, ls=ls, lw=1.5)
        ax.plot(*m, "o" if key != "ekf" else "s", color=col, ms=6, label=f"{name}: mean, 2 sd")
    sp = res["sigma_points"]
    ax.plot(sp[:, 0], sp[:, 1], "x", color="C0", ms=7, label="sigma points, moved")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="upper left", fontsize=8, bbox_to_anchor=(1.02, 1.0))
    fig.tight_layout()
    return _close(fig)


def particle_ambiguity(snaps: list[dict], floor=((-0.5, 3.5), (-0.5, 3.5))):
    """Particles on the floor (top) and their headings (bottom) at each snapshot; the
    true heading solid, its reflection (Northstar's sign error) dashed."""
    n = len(snaps)
    fig, axes = plt.subplots(2, n, figsize=(2.3 * n, 4.8))
    for j, s in enumerate(snaps):
        p, (tx, ty, tth) = s["particles"], s["truth"]
        a, b = axes[0, j], axes[1, j]
        a.plot(p[:, 0], p[:, 1], ".", ms=1, alpha=0.4)
        a.plot(tx, ty, "r+", ms=10, mew=2)
        a.set_xlim(*floor[0])
        a.set_ylim(*floor[1])
        a.set_aspect("equal")
        a.set_title(f"t = {s['t_s']:.1f} s", fontsize=10)
        a.set_xlabel("x (m)")
        b.hist(np.degrees(p[:, 2]), bins=np.arange(-180, 181, 5), color="C0")
        b.axvline(math.degrees(math.remainder(tth, 2 * math.pi)), color="r", lw=1)
        b.axvline(-math.degrees(math.remainder(tth, 2 * math.pi)), color="r", lw=1, ls="--")
        b.set_xlabel("heading (deg)")
        b.set_xlim(-180, 180)
        b.set_xticks([-180, -90, 0, 90, 180])
    axes[0, 0].set_ylabel("y (m)")
    axes[1, 0].set_ylabel("particles")
    fig.tight_layout()
    return _close(fig)


def kidnap(study: dict, kidnap_at_s: float):
    """Position error against time of the PF and the EKF when the robot is carried away:
    with beacon fixes (left) and with landmarks alone (right)."""
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.2), sharey=True)
    for ax, src, title in ((axes[0], "beacon", "beacon fixes"), (axes[1], "landmarks",
                                                                   "landmarks only")):  # fmt: skip
        for m, col, ls in (("ekf", "C3", "--"), ("pf", "C0", "-")):
            r = study[f"{m}_{src}"]
            ax.semilogy(r["t"], np.maximum(r["error_m"], 1e-3), color=col, ls=ls,
                        label=m.upper())  # fmt: skip
        ax.axvline(kidnap_at_s, color="k", lw=0.8, ls=":", label="carried away")
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("time (s)")
    axes[0].set_ylabel("position error (m)")
    axes[0].legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    return _close(fig)


def consistency(t_s: np.ndarray, nees: np.ndarray, nis: np.ndarray, dof: int = 3):
    """(a) NEES of one run against time with the chi-square 95 % band for the pose's 3
    degrees of freedom; (b) the histogram of the beacon fixes' NIS against the
    chi-square density of their ``dof``."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.2))
    lo, hi = chi2.ppf([0.025, 0.975], 3)
    a.semilogy(t_s, nees, lw=0.6)
    a.axhspan(lo, hi, color="C2", alpha=0.2, label="95 % of chi-square(3)")
    a.axhline(3, color="k", lw=0.6)
    a.set_xlabel("time (s)")
    a.set_ylabel("NEES (-)")
    a.set_title("(a) the estimation error", fontsize=10)
    a.legend(loc="lower right", fontsize=8)
    edges = np.linspace(0, 16, 33)
    b.hist(nis, bins=edges, density=True, alpha=0.6, label="NIS of the beacon fixes")
    x = np.linspace(0.01, 16, 200)
    b.plot(x, chi2.pdf(x, dof), "k", label=f"chi-square({dof}) density")
    b.set_xlabel("NIS (-)")
    b.set_ylabel("density (-)")
    b.set_title("(b) the innovations", fontsize=10)
    b.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return _close(fig)


def scores_table(rows: dict[str, dict]) -> pd.DataFrame:
    """One row per filter: ATE, RPE over 1 s and mean NEES, three significant figures."""
    out = pd.DataFrame(
        {
            name: {
                "ATE (cm)": 100 * r["ate_rmse_m"],
                "RPE over 1 s, translation (cm)": 100 * r["rpe"]["trans_rmse_m"],
                "RPE over 1 s, rotation (deg)": math.degrees(r["rpe"]["rot_rmse_rad"]),
                "mean NEES (-)": r["nees_mean"],
            }
            for name, r in rows.items()
        }
    ).T
    return out.map(lambda v: f"{v:.3g}" if np.isfinite(v) else "none")
