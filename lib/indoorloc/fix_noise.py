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
from .calibration.mount import MountCalibration, odometry_track
from .evaluation import associate, block_bootstrap_mean, log_score, nees
from .fusion.ekf import SCALE_EKF_PARAMS, EKFParams, sensor_mount
from .geometry import compose, inverse, relative, wrap_angle
from .logs import Log
from .report import _robust_std, prepare, reported_track, scored_mask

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
to 1 m (about the travel over which :func:`fix_variogram` shows ENMT482's fixes
decorrelate)."""


def fix_variogram(log: Log, mount=None, edges_m=TRAVEL_EDGES_M) -> pd.DataFrame:
    """How two fixes from one marker disagree, against the wheel travel between them.

    For every pair of fixes of one marker (``beacon_id``), the earlier fix is carried to
    the later one's time by the odometry's motion (:func:`~indoorloc.calibration.mount.
    odometry_track`) seen from the sensor's ``mount`` (default: the log's
    ``[sensors.beacon.mount]``; a :class:`~indoorloc.calibration.mount.MountCalibration`
    also applies its travel and turn scales); the residual is the later fix minus that
    prediction. No reference enters: for small travel the odometry barely drifts, so the
    residual is the part of the fix error that changes between the two.

    Returns
    -------
    DataFrame
        One row per travel bin: ``pairs``, median time lag, the residual's robust std per
        axis (1.4826 MAD, ``x_m``, ``y_m``, ``theta_deg``), and ``stated_m``, the median
        std the log states for one fix (root of the mean of ``var_x`` and ``var_y``).
        Independent fixes would give about ``sqrt(2) * stated_m`` already in the first bin.
    """
    b = log.beacon
    if b is None or "beacon_id" not in b or log.odometry is None:
        raise ValueError("fix_variogram needs beacon fixes with beacon_id and odometry")
    speed, yaw = 1.0, 1.0
    if isinstance(mount, MountCalibration):
        speed, yaw, mount = mount.speed_scale, mount.yaw_scale, mount.mount
    m = np.asarray(sensor_mount(log.meta, "beacon") if mount is None else mount, dtype=float)
    od = log.odometry
    t_od = od["t"].to_numpy(dtype=float)
    track = odometry_track(od, speed, yaw)
    travel = np.concatenate([[0.0], np.cumsum(np.abs(od["v"].to_numpy()[1:]) * np.diff(t_od))])
    t = b["t"].to_numpy(dtype=float)
    base = np.column_stack([np.interp(t, t_od, track[:, k]) for k in range(3)])
    s = np.interp(t, t_od, travel)
    fix = b[["x", "y", "theta"]].to_numpy(dtype=float)
    var = b[["var_x", "var_y"]].to_numpy(dtype=float) if "var_x" in b else None
    ids = b["beacon_id"].to_numpy()
    parts = []
    for j in np.unique(ids):
        k = np.flatnonzero(ids == j)
        a, c = np.triu_indices(len(k), 1)
        a, c = k[a], k[c]
        mm = np.broadcast_to(m, (len(a), 3))
        pred = compose(compose(compose(fix[a], inverse(mm)), relative(base[a], base[c])), mm)
        d = fix[c] - pred
        d[:, 2] = wrap_angle(d[:, 2])
        parts.append(np.column_stack([s[c] - s[a], t[c] - t[a], d]))
    p = np.concatenate(parts)
    stated = math.sqrt(float(np.median(var.mean(axis=1)))) if var is not None else math.nan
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
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Fix settings chosen by the log score on one half of ``log``, scored on the other.

    ``log`` is prepared as :func:`~indoorloc.report.analyse` prepares it (its mount
    estimated from the whole log, which needs no reference); ``method`` then runs online
    over the whole log once per setting of ``grid`` (``base`` with the grid's
    :class:`~indoorloc.fusion.ekf.EKFParams` fields replaced). Each half (split at
    ``split_s``, default halfway through the beacon fixes, or the landmark sightings of a
    log without them; ``min_fix_travel_m`` is then left out of the grid, having nothing
    to thin) picks the setting of lowest mean log score on its own scored rows; the other
    half is scored with that pick.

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
    settings.append({k: getattr(base, k) for k in names})
    rows, per_row = [], {}
    for i, setting in enumerate(settings):
        params = replace(base, **setting)
        est = reported_track(
            ready, fusion.localize(ready, fusion.make(method, ready, params=params))
        )
        a = associate(gt, est)
        ok = np.isfinite(a.cov).all(axis=(1, 2))
        t_ok = a.t_s[ok]
        keep = scored_mask(gt, a.t_s)[ok]
        err = a.position_error_m[ok]
        score, n = log_score(a), nees(a)
        for half, side in (("first", t_ok < split), ("second", t_ok >= split)):
            k = keep & side
            per_row[i, half] = (t_ok[k], n[k], err[k])
            rows.append({
                **setting, "setting": i, "half": half,
                "log_score": float(np.mean(score[k])),
                "ate_rmse_m": float(np.sqrt(np.mean(err[k] ** 2))),
                "nees_mean": float(np.mean(n[k])), "rows": int(k.sum()),
            })  # fmt: skip
    table = pd.DataFrame(rows)
    base_i = len(settings) - 1
    on_grid = table[table["setting"] != base_i]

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
