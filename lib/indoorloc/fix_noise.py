"""How noisy a log's absolute fixes are, and what the filter should make of them.

Two questions the "Real robots" chapter asks of ENMT482's fiducial fixes, each of which
works on any log with beacon fixes:

* :func:`fix_variogram`, no reference needed: how far two fixes from one marker
  disagree once the odometry's motion between them is taken out, against the wheel
  travel between them. Fixes from a standing robot that agree to millimetres while the
  log states centimetres are copies of one error, not independent readings.
* :func:`fix_settings_held_out`: which of a grid of fix settings
  (:attr:`~indoorloc.fusion.ekf.EKFParams.fix_var_factor`,
  :attr:`~indoorloc.fusion.ekf.EKFParams.min_fix_travel_m`) the log score
  (:func:`~indoorloc.evaluation.log_score`) picks on one half of a log, scored on the
  other half.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import numpy as np
import pandas as pd

from . import fusion
from .evaluation import associate, block_bootstrap_mean, log_score, nees
from .fusion.ekf import SCALE_EKF_PARAMS, EKFParams, sensor_mount
from .fusion.smoother import smooth
from .geometry import compose, inverse, relative, wrap_angle
from .logs import Log
from .report import _robust_std, prepare, reported_track, scored_mask
from .robot import PIONEER_3DX

__all__ = [
    "FIX_GRID",
    "TRAVEL_EDGES_M",
    "fix_settings_held_out",
    "fix_variogram",
]

TRAVEL_EDGES_M = (0.0, 0.01, 0.05, 0.1, 0.25, 0.5, 1.0, 2.0)
"""Default bins of :func:`fix_variogram` (m of wheel travel between two fixes)."""

FIX_GRID = {
    "fix_var_factor": (1.0, 2.0, 4.0, 8.0, 16.0),
    "min_fix_travel_m": (0.0, 0.1, 0.25, 0.5, 1.0),
}
"""Settings :func:`fix_settings_held_out` chooses among: the variance factor in octaves
from 1 (independent fixes) to 16, and the travel between applied fixes from 0 (every fix)
to 1 m (over which :func:`fix_variogram` shows ENMT482's fixes of one marker drifting
apart by several centimetres, as much as one fix's robust error)."""


def _pairs_within(s: np.ndarray, reach: float) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs ``(i, j)``, ``i < j``, of a non-decreasing ``s`` with ``s_j - s_i < reach``."""
    end = np.searchsorted(s, s + reach, side="left")
    counts = end - np.arange(len(s)) - 1
    i = np.repeat(np.arange(len(s)), counts)
    j = i + 1 + (np.arange(len(i)) - np.repeat(np.cumsum(counts) - counts, counts))
    return i, j


def fix_variogram(log: Log, mount=None, edges_m=TRAVEL_EDGES_M) -> pd.DataFrame:
    """How two fixes from one marker disagree, against the wheel travel between them
    (the mean of the two wheels' absolute travel, as :attr:`~indoorloc.fusion.ekf.
    EKFParams.min_fix_travel_m` counts it).

    For every pair of fixes of one marker (``beacon_id``; a log without it, such as a
    Northstar's, is one beacon) less than ``edges_m[-1]`` of travel apart, the earlier fix
    is carried to the later one's time by dead reckoning (``odometry``, from the log's
    wheels or odometry stream) seen from the sensor's ``mount`` (x, y, theta; default the
    log's ``[sensors.beacon.mount]``); the residual is the later fix minus that
    prediction. No reference enters: over a short travel dead reckoning barely drifts,
    so the residual is the part of the fix error that changed between the two.

    Returns
    -------
    DataFrame
        One row per travel bin: ``pairs``, median time lag, the residual's robust std per
        axis (1.4826 MAD, ``x_m``, ``y_m``, ``theta_deg``), and ``stated_m``, the median
        std the log states for one fix (root of the mean of ``var_x`` and ``var_y``; NaN
        when it states none). Independent fixes would give about ``sqrt(2) * stated_m``
        already in the first bin.
    """
    b = log.beacon
    if b is None:
        raise ValueError("fix_variogram needs beacon fixes")
    m = np.asarray(sensor_mount(log.meta, "beacon") if mount is None else mount, dtype=float)
    track = fusion.localize(log, "odometry")
    t_dr = track["t"].to_numpy(dtype=float)
    pose = track[["x", "y", "theta"]].to_numpy(dtype=float, copy=True)
    pose[:, 2] = np.unwrap(pose[:, 2])
    # wheel travel as min_fix_travel_m counts it: the mean of the two wheels' absolute
    # travel, so that turning on the spot, which moves the view, counts
    half_turn = 0.5 * (log.robot or PIONEER_3DX).wheelbase_m * np.diff(pose[:, 2])
    chord = np.hypot(*np.diff(pose[:, :2], axis=0).T)
    step = 0.5 * (np.abs(chord - half_turn) + np.abs(chord + half_turn))
    travel = np.concatenate([[0.0], np.cumsum(step)])
    b = b.sort_values("t", kind="stable")
    t = b["t"].to_numpy(dtype=float)
    base = np.column_stack([np.interp(t, t_dr, pose[:, k]) for k in range(3)])
    s = np.interp(t, t_dr, travel)
    fix = b[["x", "y", "theta"]].to_numpy(dtype=float)
    ids = b["beacon_id"].to_numpy() if "beacon_id" in b else np.zeros(len(b), dtype=int)
    parts = []
    for j in np.unique(ids):
        k = np.flatnonzero(ids == j)
        a, c = _pairs_within(s[k], edges_m[-1])
        a, c = k[a], k[c]
        mm = np.broadcast_to(m, (len(a), 3))
        pred = compose(compose(compose(fix[a], inverse(mm)), relative(base[a], base[c])), mm)
        d = fix[c] - pred
        d[:, 2] = wrap_angle(d[:, 2])
        parts.append(np.column_stack([s[c] - s[a], t[c] - t[a], d]))
    p = np.concatenate(parts)
    stated = (
        math.sqrt(float(np.median(b[["var_x", "var_y"]].to_numpy(dtype=float).mean(axis=1))))
        if "var_x" in b
        else math.nan
    )
    rows = []
    for lo, hi in itertools.pairwise(edges_m):
        q = p[(p[:, 0] >= lo) & (p[:, 0] < hi)]
        rows.append({
            "travel (m)": f"{lo:g}-{hi:g}", "pairs": len(q),
            "lag_s": float(np.median(q[:, 1])) if len(q) else math.nan,
            "x_m": _robust_std(q[:, 2]), "y_m": _robust_std(q[:, 3]),
            "theta_deg": math.degrees(_robust_std(q[:, 4])), "stated_m": stated,
        })  # fmt: skip
    return pd.DataFrame(rows).set_index("travel (m)")


def fix_settings_held_out(
    log: Log,
    method: str = "ekf_scale",
    grid: dict = FIX_GRID,
    base: EKFParams = SCALE_EKF_PARAMS,
    split_s: float | None = None,
    smoothed: bool = False,
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Fix settings chosen by the log score on one half of ``log``, scored on the other.

    ``log`` is prepared as :func:`~indoorloc.report.analyse` prepares it (its mount
    estimated from the whole log, which needs no reference); ``method`` then runs online
    over the whole log once per setting of ``grid`` (``base`` with the grid's
    :class:`~indoorloc.fusion.ekf.EKFParams` fields replaced). Each half (split at
    ``split_s``, default halfway through the beacon fixes, or the landmark sightings of a
    log without them; ``min_fix_travel_m`` is then left out of the grid, having nothing
    to thin) picks the setting of lowest mean log score on its own scored rows; the other
    half is scored with that pick. ``smoothed``: the same for ``method`` run offline
    through the RTS smoother (:func:`~indoorloc.fusion.smoother.smooth`), which meets
    every fix twice, once from each side.

    Returns
    -------
    grid_scores : DataFrame
        One row per (setting, half): the grid's fields, ``half``, ``log_score``,
        ``ate_rmse_m``, ``nees_mean``, ``rows``.
    held_out : DataFrame
        One row per half scored (``first``, ``second``, then ``both``, the two pooled
        row by row): the setting picked on the other half, and its ``ate_rmse_m``,
        ``nees_mean`` with a 95 % block-bootstrap interval (``nees_low``, ``nees_high``,
        :func:`~indoorloc.evaluation.block_bootstrap_mean`), ``log_score`` and ``rows``
        there; beside them, the same for ``base``'s own setting (``base_*``).
    """
    ready, _ = prepare(log)
    gt = ready.ground_truth
    fixes = ready.beacon if ready.beacon is not None else ready.landmark_obs
    if gt is None or fixes is None:
        raise ValueError("fix_settings_held_out needs a reference and beacon or landmark fixes")
    t = fixes["t"].to_numpy(dtype=float)
    split = 0.5 * (t.min() + t.max()) if split_s is None else float(split_s)
    if ready.beacon is None:  # thinning acts on beacon fixes only: no settings that tie
        grid = {k: v for k, v in grid.items() if k != "min_fix_travel_m"}
    names = list(grid)
    settings = [dict(zip(names, v, strict=True)) for v in itertools.product(*grid.values())]
    n_grid = len(settings)
    stated = {k: getattr(base, k) for k in names}
    if stated in settings:  # base's own setting is a grid point: that run serves both
        base_i = settings.index(stated)
    else:
        base_i = n_grid
        settings.append(stated)
    rows, per_row = [], {}
    for i, setting in enumerate(settings):
        params = replace(base, **setting)
        if smoothed:
            track = smooth(ready, method, params=params)
        else:
            track = fusion.localize(ready, fusion.make(method, ready, params=params))
        est = reported_track(ready, track)
        a = associate(gt, est)
        ok = np.isfinite(a.cov).all(axis=(1, 2))
        t_ok = a.t_s[ok]
        keep = scored_mask(gt, a.t_s)[ok]
        err = a.position_error_m[ok]
        score, n = log_score(a), nees(a)
        for half, side in (("first", t_ok < split), ("second", t_ok >= split)):
            k = keep & side
            if not k.any():
                raise ValueError(
                    f"fix_settings_held_out: no scored reference row in the "
                    f"{half} half (split at t = {split:.3f} s)"
                )
            per_row[i, half] = (t_ok[k], n[k], err[k])
            rows.append({
                **setting, "setting": i, "half": half,
                "log_score": float(np.mean(score[k])),
                "ate_rmse_m": float(np.sqrt(np.mean(err[k] ** 2))),
                "nees_mean": float(np.mean(n[k])), "rows": int(k.sum()),
            })  # fmt: skip
    table = pd.DataFrame(rows)
    on_grid = table[table["setting"] < n_grid]

    def summary(parts: list, prefix: str = "") -> dict:
        t, n, err = (np.concatenate(x) for x in zip(*parts, strict=True))
        low, high = block_bootstrap_mean(n, t)
        return {
            f"{prefix}ate_rmse_m": float(np.sqrt(np.mean(err**2))),
            f"{prefix}nees_mean": float(np.mean(n)),
            f"{prefix}nees_low": low, f"{prefix}nees_high": high,
        }  # fmt: skip

    picks, chosen_parts, base_parts = [], [], []
    for half, other in (("first", "second"), ("second", "first")):
        chosen = on_grid[on_grid["half"] == other].sort_values("log_score").iloc[0]
        mine = table[(table["setting"] == chosen["setting"]) & (table["half"] == half)].iloc[0]
        chosen_parts.append(per_row[int(chosen["setting"]), half])
        base_parts.append(per_row[base_i, half])
        picks.append({
            "scored half": half, **{k: chosen[k] for k in names},
            **summary([chosen_parts[-1]]), "log_score": mine["log_score"], "rows": mine["rows"],
            **summary([base_parts[-1]], "base_"),
        })  # fmt: skip
    n_rows = sum(p["rows"] for p in picks)
    score = sum(p["log_score"] * p["rows"] for p in picks) / n_rows
    picks.append({
        "scored half": "both", **{k: math.nan for k in names}, **summary(chosen_parts),
        "log_score": score, "rows": n_rows, **summary(base_parts, "base_"),
    })  # fmt: skip
    held = pd.DataFrame(picks).set_index("scored half")
    on_grid = on_grid.drop(columns="setting")
    return on_grid.reset_index(drop=True), held
