"""Northstar accuracy against distance from the origin (thesis Sec. 4.7, 4.9.1).

The thesis placed the robot at measured points along lines from the origin, collected
20 frames at each with the Northstar N-point window and compared their mean with the
ruler's position. :func:`accuracy_curve` repeats that on the model: test points at
given distances from the origin (random bearings and headings), a 20-frame window at
each, over several independent installations (one lab is one installation: the
projector's tilt, the ceiling and the detector's yaw are drawn once per installation).

Statistics at each distance are computed *within* an installation across its test
points, as the thesis did in its one lab, then averaged over installations:

* position error: distance between the windowed fix and the true position;
* heading error: |wrapped difference| between the windowed heading and the truth
  (frames with a wrong sign included: they pull the window's mean);
* sign-flip rate: the share of single frames whose heading lies nearer the mirrored
  heading -theta than theta (test headings are kept 45-135 deg from the spot axis,
  facing across it, so that the two are well apart and a wrong sign shows);
* frame spread: the largest deviation of one frame's x or y from the window's mean
  (the thesis: "up to 90 cm at 2.5 m").

:func:`fit` tunes the model's free parameters to the thesis's figures (:data:`THESIS`)
and :data:`SIGN_FLIP_ONSET` with Nelder-Mead on common random numbers (fixed seeds make
the objective smooth).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.optimize import minimize

from ..geometry import wrap_angle
from ..sensors.northstar import Northstar, NorthstarParams, Projector
from . import register

__all__ = [
    "THESIS",
    "accuracy_curve",
    "fit",
    "northstar_accuracy",
    "residuals",
    "thesis_comparison",
]

THESIS = {
    "mean_within_2m": {"position_m": 0.06, "heading_deg": 4.0},
    "up_to_at_2m": {"position_m": 0.09, "heading_deg": 11.0},
    "up_to_at_2p5m": {"position_m": 0.40, "heading_deg": 22.0},
    "frame_spread_at_2p5m_m": 0.90,
    "errors_grow_from_m": 1.8,
    "sign_ambiguous_from_m": 1.5,
}
"""The thesis's Northstar figures (Sec. 2.1.2.2, 4.7, 4.7.2, 4.9.1; facts.md).
"Up to" is read as the 95th percentile over an installation's test points."""

SIGN_FLIP_ONSET = 0.02
"""Share of frames with a wrong heading sign at 1.5 m. Chosen: the thesis says the sign
became unreliable from 1.5 m but gives no rate."""

DISTANCES_M = tuple(0.25 * i for i in range(13))
"""Test distances from the origin, 0 to 3 m (the thesis's lines reached 3 m)."""

WINDOW = 20
"""Frames per test point (thesis Sec. 4.9.1: 20 data points with the N-point window)."""


def _test_points(rng, distances_m, n_bearings):
    """(n_points, 3) detector poses, and each point's distance index."""
    d = np.repeat(np.asarray(distances_m, dtype=float), n_bearings)
    bearing = rng.uniform(-np.pi, np.pi, d.size)
    heading = rng.uniform(np.pi / 4, 3 * np.pi / 4, d.size) * rng.choice([-1.0, 1.0], d.size)
    poses = np.column_stack([d * np.cos(bearing), d * np.sin(bearing), heading])
    return poses, np.repeat(np.arange(len(distances_m)), n_bearings)


def accuracy_curve(
    params: NorthstarParams,
    distances_m=DISTANCES_M,
    n_installations: int = 16,
    n_bearings: int = 24,
    window: int = WINDOW,
    seed: int = 0,
) -> dict:
    """Error of the windowed Northstar fix against distance from the origin.

    Returns a dict of arrays over ``distances_m``: ``position_mean_m``,
    ``position_p95_m``, ``heading_mean_deg``, ``heading_p95_deg`` (each the average
    over installations of the statistic across one installation's test points),
    ``sign_flip_rate`` (per frame), ``fix_rate`` (share of test points with a fix) and
    ``frame_spread_m`` (mean over points of the largest frame deviation).
    """
    distances_m = np.asarray(distances_m, dtype=float)
    n_d = len(distances_m)
    keys = ("position_mean_m", "position_p95_m", "heading_mean_deg", "heading_p95_deg")
    acc = {k: np.zeros(n_d) for k in keys}
    counted = np.zeros(n_d)
    flips = np.zeros(n_d)
    frames_seen = np.zeros(n_d)
    fixes = np.zeros(n_d)
    spread = np.zeros(n_d)
    n_points = n_d * n_bearings
    for inst in range(n_installations):
        poses, which = _test_points(np.random.default_rng([seed, inst, 1]), distances_m, n_bearings)
        frames = np.repeat(poses, window, axis=0)
        t = np.arange(len(frames)) / params.rate_hz
        fix = Northstar(
            replace(params, window_size=window), [Projector(0)], np.random.default_rng([seed, inst])
        ).measure(t, frames)
        raw = Northstar(
            replace(params, window_size=1), [Projector(0)], np.random.default_rng([seed, inst])
        ).measure(t, frames)
        # the fix at the last frame of a stay averages exactly that stay's frames
        k = np.rint((fix["t"].to_numpy() - params.latency_s) * params.rate_hz).astype(int)
        last = k % window == window - 1
        point = k[last] // window
        est = fix[["x", "y", "theta"]].to_numpy()[last]
        truth = poses[point]
        pos_err = np.hypot(*(est[:, :2] - truth[:, :2]).T)
        head_err = np.degrees(np.abs(wrap_angle(est[:, 2] - truth[:, 2])))
        # single frames: the sign of each and the scatter about the window's mean
        kr = np.rint((raw["t"].to_numpy() - params.latency_s) * params.rate_hz).astype(int)
        raw_point = kr // window
        th_raw, th_true = raw["theta"].to_numpy(), poses[raw_point, 2]
        flipped = np.abs(wrap_angle(th_raw + th_true)) < np.abs(wrap_angle(th_raw - th_true))
        dev = _frame_deviation(raw[["x", "y"]].to_numpy(), raw_point, n_points)
        for i in range(n_d):
            at_raw = which[raw_point] == i
            frames_seen[i] += at_raw.sum()
            flips[i] += (at_raw & flipped).sum()
            fixes[i] += np.count_nonzero(which[point] == i)
            if np.any(np.isfinite(dev[which == i])):
                spread[i] += np.nanmean(dev[which == i])
            at = which[point] == i
            if not at.any():
                continue
            counted[i] += 1
            acc["position_mean_m"][i] += pos_err[at].mean()
            acc["position_p95_m"][i] += np.percentile(pos_err[at], 95)
            acc["heading_mean_deg"][i] += head_err[at].mean()
            acc["heading_p95_deg"][i] += np.percentile(head_err[at], 95)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = {k: v / counted for k, v in acc.items()}
        out["sign_flip_rate"] = flips / frames_seen
    out["fix_rate"] = fixes / (n_installations * n_bearings)
    out["frame_spread_m"] = spread / n_installations
    out["distance_m"] = distances_m
    return out


def _frame_deviation(xy, point, n_points):
    """Per test point: the largest |x - mean x| or |y - mean y| among its frames."""
    dev = np.full(n_points, np.nan)
    order = np.argsort(point, kind="stable")
    xy, point = xy[order], point[order]
    bounds = np.flatnonzero(np.diff(point)) + 1
    for seg_xy, p in zip(np.split(xy, bounds), np.split(point, bounds), strict=True):
        if len(p):
            dev[p[0]] = np.abs(seg_xy - seg_xy.mean(axis=0)).max()
    return dev


# ---- fitting the model to the thesis ----

_FREE = (
    "centroid_noise_units",
    "centroid_noise_exponent",
    "specular_exponent",
    "diffuse_fraction",
    "halo_offset_sigma_m",
    "projector_tilt_sigma_rad",
    "detector_yaw_sigma_rad",
    "sign_flip_contrast",
    "sign_flip_steepness",
)
"""The parameters :func:`fit` adjusts; the rest are physical settings or choices."""

_FIT_DISTANCES = (0.5, 1.0, 1.5, 2.0, 2.5)


def _to_vector(p: NorthstarParams) -> np.ndarray:
    v = np.array([getattr(p, k) for k in _FREE], dtype=float)
    v[3] = v[3] / (1 - v[3])  # odds of the diffuse fraction: positive, unbounded
    return np.log(v)


def _from_vector(base: NorthstarParams, v) -> NorthstarParams:
    e = np.exp(np.asarray(v, dtype=float))
    e[3] = e[3] / (1 + e[3])
    return replace(base, **{k: float(x) for k, x in zip(_FREE, e, strict=True)})


def _pairs(curve: dict) -> dict:
    """(model, target) for each fitted figure, in SI units and fractions."""
    d = np.asarray(curve["distance_m"])
    inside = (d > 0) & (d <= 2.0 + 1e-9)
    i15, i2, i25 = (int(np.argmin(abs(d - x))) for x in (1.5, 2.0, 2.5))
    th = THESIS
    pairs = {
        "mean position within 2 m": (
            np.mean(curve["position_mean_m"][inside]),
            th["mean_within_2m"]["position_m"],
        ),
        "mean heading within 2 m": (
            np.mean(curve["heading_mean_deg"][inside]),
            th["mean_within_2m"]["heading_deg"],
        ),
        "p95 position at 2 m": (curve["position_p95_m"][i2], th["up_to_at_2m"]["position_m"]),
        "p95 heading at 2 m": (curve["heading_p95_deg"][i2], th["up_to_at_2m"]["heading_deg"]),
        "p95 position at 2.5 m": (curve["position_p95_m"][i25], th["up_to_at_2p5m"]["position_m"]),
        "p95 heading at 2.5 m": (
            curve["heading_p95_deg"][i25],
            th["up_to_at_2p5m"]["heading_deg"],
        ),
        "frame spread at 2.5 m": (curve["frame_spread_m"][i25], th["frame_spread_at_2p5m_m"]),
        "sign-flip rate at 1.5 m": (curve["sign_flip_rate"][i15], SIGN_FLIP_ONSET),
    }
    return pairs


def residuals(curve: dict) -> dict:
    """Log-ratios model / thesis for each fitted figure (0 = exact)."""
    return {k: float(np.log(m / t)) for k, (m, t) in _pairs(curve).items()}


def fit(
    base: NorthstarParams | None = None,
    seed: int = 0,
    n_installations: int = 16,
    n_bearings: int = 24,
    max_evaluations: int = 300,
) -> tuple[NorthstarParams, dict]:
    """Fit the free parameters (:data:`_FREE`) to :data:`THESIS` and the flip onset.

    Returns the fitted parameters and ``{"residuals": ..., "evaluations": n}``.
    """
    base = base or NorthstarParams()

    def cost(v):
        curve = accuracy_curve(
            _from_vector(base, v), _FIT_DISTANCES, n_installations, n_bearings, seed=seed
        )
        r = np.array(list(residuals(curve).values()))
        return float(np.sum(np.nan_to_num(r, nan=10.0) ** 2))

    res = minimize(
        cost,
        _to_vector(base),
        method="Nelder-Mead",
        options={"maxfev": max_evaluations, "xatol": 1e-3, "fatol": 1e-5},
    )
    fitted = _from_vector(base, res.x)
    curve = accuracy_curve(fitted, _FIT_DISTANCES, n_installations, n_bearings, seed=seed)
    return fitted, {"residuals": residuals(curve), "evaluations": int(res.nfev)}


_QUANTITY = {"sign-flip rate at 1.5 m": "wrong-signed frames at 1.5 m"}

COMPARISON_SEED = 1
"""Seed of the installations the model is compared on: not the fit's own (seed 0)."""


def thesis_comparison(
    params: NorthstarParams | None = None,
    seed: int = COMPARISON_SEED,
    n_installations: int = 16,
) -> list[dict]:
    """The model beside each thesis figure it was fitted to, in the thesis's units.

    The one comparison the book quotes (the sensors chapter's table and the reproduction
    scorecard): the fit's test distances, ``n_installations`` installations other than
    the fit's. Each row: ``key`` (as in :func:`residuals`), ``quantity``, ``unit``,
    ``model``, ``thesis`` (None where the thesis gives no number).
    """
    curve = accuracy_curve(params or NorthstarParams(), _FIT_DISTANCES, n_installations,
                           seed=seed)  # fmt: skip
    model = {k: float(m) for k, (m, _) in _pairs(curve).items()}
    th = THESIS
    targets = {
        "mean position within 2 m": ("cm", 100, th["mean_within_2m"]["position_m"]),
        "mean heading within 2 m": ("deg", 1, th["mean_within_2m"]["heading_deg"]),
        "p95 position at 2 m": ("cm", 100, th["up_to_at_2m"]["position_m"]),
        "p95 heading at 2 m": ("deg", 1, th["up_to_at_2m"]["heading_deg"]),
        "p95 position at 2.5 m": ("cm", 100, th["up_to_at_2p5m"]["position_m"]),
        "p95 heading at 2.5 m": ("deg", 1, th["up_to_at_2p5m"]["heading_deg"]),
        "frame spread at 2.5 m": ("cm", 100, th["frame_spread_at_2p5m_m"]),
        "sign-flip rate at 1.5 m": ("%", 100, None),
    }
    rows = []
    for key, (unit, scale, thesis) in targets.items():
        rows.append(
            {
                "key": key,
                "quantity": _QUANTITY.get(key, key.replace("p95", "up to,")),
                "unit": unit,
                "model": scale * model[key],
                "thesis": None if thesis is None else scale * thesis,
            }
        )
    return rows


@register("northstar-accuracy", "Northstar error and sign flips against distance (Sec. 4.7)")
def northstar_accuracy(seed: int = 0, seeds: int = 1, quick: bool = False) -> dict:
    """The model's error curve, 0-3 m from the origin, in the thesis's terms.

    16 installations per seed (4 with ``quick``), starting from ``seed``.
    """
    n_inst = (4 if quick else 16) * seeds
    curve = accuracy_curve(NorthstarParams(), n_installations=n_inst, seed=seed)

    def rounded(a, nd):
        return [None if not np.isfinite(v) else round(float(v), nd) for v in a]

    return {
        "distance_m": rounded(curve["distance_m"], 2),
        "position_error_m": {
            "mean": rounded(curve["position_mean_m"], 4),
            "p95": rounded(curve["position_p95_m"], 4),
        },
        "heading_error_deg": {
            "mean": rounded(curve["heading_mean_deg"], 2),
            "p95": rounded(curve["heading_p95_deg"], 2),
        },
        "sign_flip_rate": rounded(curve["sign_flip_rate"], 3),
    }
