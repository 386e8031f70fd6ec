"""Analysis of one log: every applicable estimator, scored against the log's reference.

What the "Real robots" chapter and ``indoorloc report`` share:

* :func:`applicable_methods`: the registered methods a log's streams can feed;
* :func:`prepare`: the calibration steps a log calls for, estimated from the log itself
  (commanded velocities: delay and scales by
  :func:`~indoorloc.calibration.commands.calibrate_commands`; a fix sensor whose mount
  the log does not state: the mount and clock offset by
  :func:`~indoorloc.calibration.mount.calibrate_mount`);
* :func:`scored_mask`: which reference rows to score, leaving out the spans around the
  jumps an importer flagged (``ground_truth.csv`` column ``jump``: a SLAM reference that
  relocalises is wrong there, not the estimate);
* :func:`analyse`: run the methods online (and the best filter offline, smoothed) and
  score them (ATE, RPE over 1 s, error % of distance, NEES; :mod:`indoorloc.evaluation`)
  at the point the reference follows (``[source] reference_point``: the base, or the
  beacon sensor's point for a SLAM pose built from the same camera);
* :func:`held_out`: the mount calibrated on one half of a log, scored on the other;
* :func:`fix_offset_from_reference`: where the fixes sit relative to the reference pose;
* :func:`fix_error_correlation`: whether a marker's fixes share their error, by lag;
* :func:`error_by_fix_age`: where an estimate's error comes from, by time since the last fix;
* :func:`sighting_error`: one fiducial sighting against the reference, as a point
  (range, bearing) and as a full-pose fix.

:func:`write_summary_report` is the page of a batch over many logs instead
(``indoorloc report --summary DIR``, :mod:`indoorloc.experiments.batch_logs`).

:func:`write_report` (:mod:`indoorloc.reports`) executes the analysis notebook
(``reports/analysis.md``, shipped with the package) on a log with papermill and writes it
as one self-contained HTML file.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.stats import median_abs_deviation

from . import fusion
from .calibration.commands import apply_command_calibration, calibrate_commands
from .calibration.mount import (
    MountCalibration,
    _rotate,  # each row of p (N, 2) by its own angle
    apply_mount,
    calibrate_mount,
    sensor_track,
)
from .evaluation import Association, associate, evaluate, nees, rpe
from .fusion.ekf import sensor_mount
from .fusion.marker_map import marker_map, point_landmarks, point_noise
from .fusion.smoother import smooth, smooth_recorded
from .geometry import wrap_angle
from .logs import Log
from .reports import NOTEBOOK, write_report

__all__ = [
    "JUMP_MARGIN_S",
    "JUMP_MERGE_S",
    "NOTEBOOK",
    "SMOOTHED",
    "Analysis",
    "analyse",
    "applicable_methods",
    "error_by_fix_age",
    "fix_error_correlation",
    "fix_offset_from_reference",
    "held_out",
    "plot_errors",
    "plot_trajectories",
    "prepare",
    "recommended_verdict",
    "reference_std_m",
    "reference_vs_dead_reckoning",
    "reported_track",
    "scored_mask",
    "scored_rpe",
    "sighting_error",
    "verdict_text",
    "write_report",
    "write_summary_report",
]

MOTION = ("odometry", "wheels")

NEEDS: dict[str, tuple[str, ...]] = {
    "gyrodometry": ("gyro",),
    "gyrodometry_switching": ("gyro",),
    "method1": ("gyro", "beacon"),
    "method2": ("gyro", "beacon"),
    "ekf_coloured": ("beacon",),
    "ekf_coloured_thinned": ("beacon",),
    "ekf_marker": ("beacon",),
}
"""Streams a method needs beyond a motion stream (the thesis's switching methods need the
gyro and Northstar; the coloured filter models Northstar's errors, the marker filter the
map errors of fiducial fixes)."""

SKIPPED = ("ekf_filterpy", "northstar", "smoother", "isam2")
"""Not run: the filterpy EKF is the same filter as ``ekf`` (its test reference), the
Northstar window average is a sensor, not a localization of the whole run, and the
factor-graph smoothers (:mod:`~indoorloc.fusion.factor_graph`) would add some 15 s
(solve and marginals) on a 70k-message log to a report meant to take under a minute
(asked for by name, they run like any method)."""

JUMP_MERGE_S = 60.0
"""Flagged jumps closer than this form one span: a reference that jumps away and back."""
JUMP_MARGIN_S = 5.0
"""Margin left out either side of a span: the reference settles after a relocalisation."""


def applicable_methods(log: Log) -> list[str]:
    """Registered methods that ``log``'s streams can feed, in name order."""
    if not any(s in log.streams for s in MOTION):
        return []
    return [
        m
        for m in fusion.method_names()
        if m not in SKIPPED and all(s in log.streams for s in NEEDS.get(m, ()))
    ]


def _needs_mount(log: Log) -> bool:
    from .calibration.from_log import mount_unstated

    return mount_unstated(log)


def prepare(log: Log, mount: MountCalibration | str | None = "auto") -> tuple[Log, dict]:
    """The log the estimators should see, and what was done to it.

    Commanded velocities (``[source] odometry_is_commands``) lead and overstate the motion:
    when the log has landmark sightings the delay and scales are estimated from them
    (:func:`~indoorloc.calibration.commands.calibrate_commands`) and applied to the commands.

    A beacon whose mount the log does not state (``[source] beacon_mount_stated =
    false``) and whose fixes carry the marker in the sensor's frame gets its mount from
    ``mount``: ``"auto"`` estimates it from the log (:func:`calibrate_mount`), a
    :class:`MountCalibration` is used as given (one estimated on another part of the
    log), None leaves the stated (zero) mount.
    """
    src = log.meta.get("source", {})
    info: dict = {}
    if src.get("odometry_is_commands") and log.landmark_obs is not None:
        cal = calibrate_commands(log, jackknife=False)
        log = apply_command_calibration(log, cal)
        info = {
            "delay_s": cal.delay_s,
            "v_scale": cal.v_scale,
            "omega_scale": cal.omega_scale,
            "pairs": cal.pairs,
        }
    if mount is not None and _needs_mount(log):
        m = calibrate_mount(log) if isinstance(mount, str) else mount
        log = apply_mount(log, m)
        info["mount"] = {
            "x_m": m.x_m,
            "y_m": m.y_m,
            "theta_rad": m.theta_rad,
            "delay_s": m.delay_s,
            "pairs": m.pairs,
        }
    return log, info


STREAMS_NOT_SENSED = ("ground_truth", "landmarks")
"""Streams of a log that are not sensor readings (the reference, the landmark map)."""


def recommended_verdict(log: Log) -> dict:
    """What ``indoorloc report`` opens with: the recommended estimator on ``log`` as is.

    Runs :data:`~indoorloc.fusion.DEFAULT_METHOD` over the log (it calibrates itself and
    picks its state blocks; :mod:`indoorloc.fusion.recommended`) and returns what it
    chose (``variant``, ``blocks``, ``calibration``), its health (responses per stream,
    ``divergence_spans_s``), its ``ate_rmse_m`` and ``nees_mean`` on the scored rows
    where the log has a reference (NaN otherwise), the ``estimate`` itself, and
    ``warnings``: divergence spans, streams the estimator does not use, sensors whose
    noise the log does not state (the filter's defaults stand in); ``estimator``, the
    estimator after its run (:func:`analyse` takes it instead of running it again).
    """
    est = fusion.make(fusion.DEFAULT_METHOD, log)
    frame = fusion.localize(log, est)
    info = est.describe()
    seen = Log(est.meta, log.streams)  # the calibrated meta: an estimated mount counts
    track = reported_track(seen, frame)
    ate = nees_mean = math.nan
    if log.ground_truth is not None:
        s = _score(log.ground_truth, track)
        ate, nees_mean = s["ate_rmse_m"], s["nees_mean"]
    warnings_ = [
        f"innovations above their bound at t = {a:.1f}-{b:.1f} s: covariance inflated or "
        "pose reset (a sensor noisier than stated, or a filter gone wrong)"
        for a, b in info["divergence_spans_s"]
    ]
    f = est.filter
    unused = [
        name
        for name in log.streams
        if name not in STREAMS_NOT_SENSED
        and (getattr(f, f"on_{name}", None) is None or (name == "landmark_obs" and not f.landmarks))
    ]
    if unused:
        warnings_.append(f"streams not used: {', '.join(unused)}")
    silent = [
        name
        for name, sensor in log.meta.get("sensors", {}).items()
        if isinstance(sensor, dict) and sensor.get("logged", True) and not sensor.get("noise")
    ]
    if silent:
        warnings_.append(f"sensors without stated noise (defaults used): {', '.join(silent)}")
    return {
        **info,
        "ate_rmse_m": ate,
        "nees_mean": nees_mean,
        "warnings": warnings_,
        "estimate": track,
        "estimator": est,
    }


def verdict_text(v: dict) -> str:
    """:func:`recommended_verdict` as a few lines for a person."""
    from .fusion.recommended import summary_lines

    if math.isfinite(v["ate_rmse_m"]):
        score = f"ATE {v['ate_rmse_m']:.3f} m, mean NEES {v['nees_mean']:.2f} (3: consistent)"
    else:
        score = "no reference: ATE and NEES cannot be scored"
    lines = [f"Recommended estimator: {v['method']}", score, *summary_lines(v)]
    lines += [f"warning: {w}" for w in v["warnings"]] or ["no warnings"]
    return "\n".join(lines)


def reported_track(log: Log, estimate: pd.DataFrame) -> pd.DataFrame:
    """``estimate`` (of the base) at the point ``log``'s reference follows.

    ``[source] reference_point = "beacon"``: the beacon sensor's point, through its mount
    (:func:`~indoorloc.calibration.mount.sensor_track`); otherwise the base itself.
    """
    if log.meta.get("source", {}).get("reference_point") == "beacon":
        return sensor_track(estimate, sensor_mount(log.meta, "beacon"))
    return estimate


def scored_mask(ground_truth: pd.DataFrame, t_s: np.ndarray) -> np.ndarray:
    """Which of the times ``t_s`` to score: outside the spans around flagged jumps.

    Jumps within :data:`JUMP_MERGE_S` of each other join into one span; the span is
    widened by :data:`JUMP_MARGIN_S` either side. Without a ``jump`` column every time counts.
    """
    t_s = np.asarray(t_s, dtype=float)
    if "jump" not in ground_truth:
        return np.ones(len(t_s), dtype=bool)
    tj = ground_truth["t"].to_numpy(dtype=float)[ground_truth["jump"].to_numpy() != 0]
    keep = np.ones(len(t_s), dtype=bool)
    for lo, hi in jump_spans(tj):
        keep &= (t_s < lo - JUMP_MARGIN_S) | (t_s > hi + JUMP_MARGIN_S)
    return keep


def jump_spans(t_jumps: np.ndarray) -> list[tuple[float, float]]:
    """(first, last) time of each run of jumps closer than :data:`JUMP_MERGE_S`."""
    spans: list[tuple[float, float]] = []
    for t in np.sort(np.asarray(t_jumps, dtype=float)):
        if spans and t - spans[-1][1] < JUMP_MERGE_S:
            spans[-1] = (spans[-1][0], t)
        else:
            spans.append((t, t))
    return spans


@dataclass
class Analysis:
    """Every method's estimate on one log and, where there is a reference, its scores."""

    log: Log
    calibration: dict
    estimates: dict[str, pd.DataFrame]
    scores: pd.DataFrame | None
    """One row per method: ATE, RPE, error %, NEES on the scored rows (None: no reference)."""
    scored_fraction: float
    filters: dict[str, fusion.Estimator] = field(default_factory=dict)
    """Each online method's estimator after the run (its NIS log, learnt states)."""


def _subset(a: Association, keep: np.ndarray) -> Association:
    k = keep
    return Association(a.t_s[k], a.estimate[k], a.truth[k], a.cov[k], a.distance_m[k])


def scored_rpe(a: Association, keep: np.ndarray, delta_s: float = 1.0) -> dict:
    """RPE over ``delta_s`` within each unbroken run of scored rows (no pair spans a gap)."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], keep.astype(int), [0]])))
    sq_t = sq_r = 0.0
    pairs = 0
    for lo, hi in zip(edges[::2], edges[1::2], strict=True):
        r = rpe(_subset(a, np.arange(lo, hi)), delta_s)
        if r["pairs"]:
            sq_t += r["trans_rmse_m"] ** 2 * r["pairs"]
            sq_r += r["rot_rmse_rad"] ** 2 * r["pairs"]
            pairs += r["pairs"]
    if not pairs:
        return {"trans_rmse_m": math.nan, "rot_rmse_rad": math.nan, "pairs": 0}
    return {
        "trans_rmse_m": math.sqrt(sq_t / pairs),
        "rot_rmse_rad": math.sqrt(sq_r / pairs),
        "pairs": pairs,
    }


def _score(gt: pd.DataFrame, est: pd.DataFrame, window_s=None) -> dict:
    a = associate(gt, est)
    keep = scored_mask(gt, a.t_s)
    if window_s is not None:
        keep &= (a.t_s >= window_s[0]) & (a.t_s < window_s[1])
    err = a.position_error_m[keep]
    has_cov = np.isfinite(a.cov).all(axis=(1, 2))
    n = nees(a)[keep[has_cov]] if has_cov.any() else []
    r = scored_rpe(a, keep)
    full = evaluate(gt, est)
    return {
        "ate_rmse_m": float(np.sqrt(np.mean(err**2))),
        "ate_all_rows_m": full["ate_rmse_m"],
        "rpe_1s_m": r["trans_rmse_m"],
        "rpe_1s_deg": math.degrees(r["rot_rmse_rad"]),
        "error_pct_final": full["error_pct_of_distance"]["final"],
        "distance_m": full["distance_m"],
        "nees_mean": float(np.mean(n)) if len(n) else math.nan,
        "rows": int(keep.sum()),
    }


SMOOTHED = ("ekf_scale",)
"""Filters also run offline through the RTS smoother (:mod:`indoorloc.fusion.smoother`);
their smoothed track is named ``<method>+rts``."""


def analyse(
    log: Log,
    methods: list[str] | None = None,
    smoothed: tuple[str, ...] = SMOOTHED,
    mount: MountCalibration | str | None = "auto",
    points: bool = False,
    options: dict[str, dict] | None = None,
    verdict: dict | None = None,
) -> Analysis:
    """Prepare ``log`` (``mount`` as for :func:`prepare`), run ``methods`` (default: every
    applicable one) online, and the ``smoothed`` ones among them offline too; score them
    all. The estimates are kept at the point the reference follows (:func:`reported_track`).

    ``points``: the fiducial sightings as point landmarks instead of full-pose fixes
    (:func:`~indoorloc.fusion.marker_map.point_landmarks`, after the mount is
    calibrated). ``options``: keyword arguments of :func:`~indoorloc.fusion.make` per
    method (e.g. ``{"ekf_scale": {"params": ...}}``), for the online and smoothed runs.
    The recommended estimator (:data:`~indoorloc.fusion.DEFAULT_METHOD`) is given the
    log as it came, since it calibrates itself (its estimate is reported through the
    mount it estimated); ``verdict``, :func:`recommended_verdict` of the same log, stands
    for that run (no second run of it) unless ``points`` or ``options`` change it.
    """
    ready, cal = prepare(log, mount)
    if points:
        ready = point_landmarks(ready)
    names = applicable_methods(ready) if methods is None else methods
    kw = options or {}
    # the recommended estimator calibrates itself: it is handed the log as it came
    source = {m: log if m == fusion.DEFAULT_METHOD and not points else ready for m in names}
    ran = {}
    if verdict is not None and not points and fusion.DEFAULT_METHOD not in kw:
        ran[fusion.DEFAULT_METHOD] = (verdict["estimator"], verdict["estimate"])
    filters, estimates, rts = {}, {}, {}
    for m in names:
        if m in ran:
            filters[m], estimates[m] = ran[m]
            continue
        f = filters[m] = fusion.make(m, source[m], **kw.get(m, {}))
        recorded = m in smoothed and source[m] is ready  # the smoother reuses this run
        if recorded:
            f.recorded = []
        estimates[m] = reported_track(Log(f.meta, source[m].streams), fusion.localize(source[m], f))
        if recorded:
            rts[m], f.recorded = smooth_recorded(f), None
    for m in smoothed:
        if m in names:
            track = rts[m] if m in rts else smooth(ready, m, **kw.get(m, {}))
            estimates[f"{m}+rts"] = reported_track(ready, track)
    gt = ready.ground_truth
    if gt is None:
        return Analysis(ready, cal, estimates, None, math.nan, filters)
    scores = pd.DataFrame({m: _score(gt, e) for m, e in estimates.items()}).T
    frac = float(scored_mask(gt, gt["t"].to_numpy()).mean())
    return Analysis(ready, cal, estimates, scores, frac, filters)


def held_out(
    log: Log,
    methods=("ekf_scale",),
    split_s: float | None = None,
    points: bool = False,
    options: dict[str, dict] | None = None,
) -> pd.DataFrame:
    """Mount calibration estimated on one half of ``log`` and scored on the other.

    The log is split at ``split_s`` (default: halfway through its fixes). For each half
    and each method, the filter runs online over the whole log with the mount from: the
    log's stated one (``"stated"``), the same half (``"same half"``, in-sample), the
    other half (``"other half"``, held out) and the whole log; ATE and NEES count only
    the scored rows of that half. ``points`` and ``options`` as for :func:`analyse`.

    Returns
    -------
    DataFrame
        One row per (scored half, mount source, method): the mount's x, y, yaw and delay,
        ``ate_rmse_m``, ``nees_mean`` and the scored ``rows``; then, as scored half
        ``"both"``, the two halves pooled (root of the row-weighted mean square error,
        row-weighted NEES).
    """
    if not _needs_mount(log):
        raise ValueError("held_out needs a log whose beacon mount is to be calibrated")
    t = log.beacon["t"].to_numpy(dtype=float)
    split = 0.5 * (t.min() + t.max()) if split_s is None else float(split_s)
    halves = {"first": (-math.inf, split), "second": (split, math.inf)}
    cals = {h: calibrate_mount(log, t_range_s=w) for h, w in halves.items()}
    cals["whole log"] = calibrate_mount(log)
    rows = []
    for half, window in halves.items():
        other = "second" if half == "first" else "first"
        sources = {
            "stated": None,
            "same half": cals[half],
            "other half": cals[other],
            "whole log": cals["whole log"],
        }
        for source, cal in sources.items():
            ready, _ = prepare(log, cal)
            if points:
                ready = point_landmarks(ready)
            m = sensor_mount(ready.meta, "beacon")
            for method in methods:
                f = fusion.make(method, ready, **(options or {}).get(method, {}))
                est = reported_track(ready, fusion.localize(ready, f))
                s = _score(ready.ground_truth, est, window)
                rows.append({
                    "scored half": half, "mount from": source, "method": method,
                    "mount_x_m": m[0], "mount_y_m": m[1], "mount_theta_rad": m[2],
                    "delay_s": cal.delay_s if cal else math.nan,
                    "ate_rmse_m": s["ate_rmse_m"], "nees_mean": s["nees_mean"],
                    "rows": s["rows"],
                })  # fmt: skip
    table = pd.DataFrame(rows)
    # both halves pooled: each scored with its own row count
    pooled = []
    for (source, method), g in table.groupby(["mount from", "method"], sort=False):
        n = g["rows"].to_numpy(dtype=float)
        pooled.append({
            "scored half": "both", "mount from": source, "method": method,
            "ate_rmse_m": float(np.sqrt(np.sum(n * g["ate_rmse_m"] ** 2) / n.sum())),
            "nees_mean": float(np.sum(n * g["nees_mean"]) / n.sum()), "rows": int(n.sum()),
        })  # fmt: skip
    return pd.concat([table, pd.DataFrame(pooled)], ignore_index=True)


AGE_EDGES_S = (0.0, 0.5, 2.0, 10.0, 30.0, math.inf)
"""Default bins of :func:`error_by_fix_age` (s since the last absolute reading)."""


def error_by_fix_age(log: Log, estimate: pd.DataFrame, edges_s=AGE_EDGES_S) -> pd.DataFrame:
    """An estimate's error on the scored rows, binned by the time since the last fix.

    The fixes are ``log``'s beacon readings, else its landmark sightings. Per bin: the
    rows, their position RMSE and share of the total squared position error, the RMS
    heading error (deg) and the mean NEES. Online, the error should grow with the age of
    the last fix (dead reckoning between fixes); a NEES that is high right after fixes
    says that the filter trusts them more than the reference does.
    """
    fixes = log.beacon if log.beacon is not None else log.landmark_obs
    if fixes is None or log.ground_truth is None:
        raise ValueError("error_by_fix_age needs a reference and beacon or landmark readings")
    gt = log.ground_truth
    a = associate(gt, estimate)
    tf = np.unique(fixes["t"].to_numpy(dtype=float))
    k = np.searchsorted(tf, a.t_s, side="right") - 1
    age = np.where(k >= 0, a.t_s - tf[np.maximum(k, 0)], math.inf)
    keep = scored_mask(gt, a.t_s)
    err2 = a.position_error_m**2
    n = np.full(len(a.t_s), math.nan)
    ok = np.isfinite(a.cov).all(axis=(1, 2))
    n[ok] = nees(a)
    total = err2[keep].sum()
    rows = []
    for lo, hi in itertools.pairwise(edges_s):
        b = keep & (age >= lo) & (age < hi)
        rows.append({
            "since last fix (s)": f"{lo:g}-{hi:g}",
            "rows": int(b.sum()),
            "ate_rmse_m": float(np.sqrt(err2[b].mean())) if b.any() else math.nan,
            "share_of_sq_error": float(err2[b].sum() / total) if total > 0 else math.nan,
            "heading_rms_deg": (
                math.degrees(float(np.sqrt(np.mean(a.heading_error_rad[b] ** 2))))
                if b.any() else math.nan
            ),
            "nees_mean": float(np.nanmean(n[b])) if np.isfinite(n[b]).any() else math.nan,
        })  # fmt: skip
    return pd.DataFrame(rows).set_index("since last fix (s)")


FIX_LAG_EDGES_S = (0.0, 0.3, 1.0, 3.0, 10.0, 30.0, math.inf)
"""Default bins of :func:`fix_error_correlation` (s between two sightings of one marker)."""


def fix_error_correlation(log: Log, edges_s=FIX_LAG_EDGES_S) -> pd.DataFrame:
    """How the errors of two fixes from one marker correlate, against the lag between them.

    Each fix's error against the reference (interpolated at the fix's time; scored rows
    only), divided by the fix's stated std (``var_x``, ``var_y``, ``var_theta``), is
    paired with that of every later fix from the same marker (``beacon_id``); per lag bin
    and axis, the correlation of the pairs (both orders, so it is symmetric). A marker
    map error shared by every sighting keeps it near 1 at every lag; errors that follow
    the viewpoint fall with the lag. For a reference that follows the fix sensor's
    point (``[source] reference_point = "beacon"``), as ENMT482's does.
    """
    gt, b = log.ground_truth, log.beacon
    need = ("beacon_id", "var_x", "var_y", "var_theta")
    if gt is None or b is None or any(c not in b for c in need):
        raise ValueError(f"fix_error_correlation needs a reference and beacon columns {need}")
    t = b["t"].to_numpy(dtype=float)
    ref = _pose_at(gt, t)
    e = b[["x", "y", "theta"]].to_numpy(dtype=float) - ref
    e[:, 2] = wrap_angle(e[:, 2])
    z = e / np.sqrt(b[["var_x", "var_y", "var_theta"]].to_numpy(dtype=float))
    keep = scored_mask(gt, t)
    ids = b["beacon_id"].to_numpy()
    lags, zi, zj = [], [], []
    for j in np.unique(ids[keep]):
        k = np.flatnonzero(keep & (ids == j))
        a, c = np.triu_indices(len(k), 1)
        lags.append(np.abs(t[k[c]] - t[k[a]]))
        zi.append(z[k[a]])
        zj.append(z[k[c]])
    lag, zi, zj = np.concatenate(lags), np.concatenate(zi), np.concatenate(zj)
    rows = []
    for lo, hi in itertools.pairwise(edges_s):
        m = (lag > lo) & (lag <= hi)
        row = {"lag (s)": f"{lo:g}-{hi:g}", "pairs": int(m.sum())}
        for axis, name in enumerate(("x", "y", "theta")):
            u = np.concatenate([zi[m, axis], zj[m, axis]])
            v = np.concatenate([zj[m, axis], zi[m, axis]])
            row[f"corr_{name}"] = float(np.corrcoef(u, v)[0, 1]) if m.sum() > 2 else math.nan
        rows.append(row)
    return pd.DataFrame(rows).set_index("lag (s)")


def _pose_at(frame: pd.DataFrame, t_s: np.ndarray) -> np.ndarray:
    """``frame``'s pose (N, 3) linearly interpolated at ``t_s``; the heading unwrapped
    first and left unwrapped (callers wrap their differences)."""
    t = frame["t"].to_numpy(dtype=float)
    th = np.unwrap(frame["theta"].to_numpy(dtype=float))
    xy = [np.interp(t_s, t, frame[c].to_numpy(dtype=float)) for c in ("x", "y")]
    return np.column_stack([*xy, np.interp(t_s, t, th)])


def _robust_std(e: np.ndarray) -> float:
    """1.4826 MAD: the std of a normal sample, unmoved by a few outliers (NaN if empty)."""
    return float(median_abs_deviation(e, scale="normal")) if len(e) else math.nan


def sighting_error(log: Log) -> pd.DataFrame:
    """Each fiducial sighting of ``log`` against its reference, as a point and as a pose.

    The reference (interpolated at the sighting, scored rows only) is taken for the
    camera's pose, as for a reference that follows the camera's point
    (``[source] reference_point = "beacon"``, at the importer's zero mount). As a
    point: the marker's range and bearing from that pose against its mapped position
    (the bearing error also times the range: the sideways shift it stands for); as a
    full-pose fix: the fix's x, y and heading against the reference.

    Returns
    -------
    DataFrame
        One row per quantity: its robust std (1.4826 MAD), its RMS (outliers count)
        and the median std the log states for it (:func:`~indoorloc.fusion.marker_map.
        point_noise` for the point; ``var_x``, ``var_y``, ``var_theta`` for the fix).
    """
    gt, b = log.ground_truth, log.beacon
    if gt is None or b is None:
        raise ValueError("sighting_error needs a reference and beacon.csv")
    markers = marker_map(log.meta)
    stated = point_noise(log)
    t = b["t"].to_numpy(dtype=float)
    ref = _pose_at(gt, t)
    keep = scored_mask(gt, t)
    m = np.array([markers[int(j)][0] for j in b["beacon_id"]])
    d = m - ref[:, :2]
    r_ref = np.hypot(d[:, 0], d[:, 1])
    rel = b[["rel_x", "rel_y"]].to_numpy(dtype=float)
    e_range = np.hypot(rel[:, 0], rel[:, 1]) - r_ref
    e_bearing = wrap_angle(
        np.arctan2(rel[:, 1], rel[:, 0]) - (np.arctan2(d[:, 1], d[:, 0]) - ref[:, 2])
    )
    errors = {
        "point: range (m)": (e_range, stated["std_range_m"]),
        "point: bearing (deg)": (
            np.degrees(e_bearing),
            np.degrees(stated["std_bearing_rad"]),
        ),
        "point: bearing x range (m)": (
            e_bearing * r_ref,
            stated["std_bearing_rad"] * stated["range"],
        ),
        "pose fix: x (m)": (b["x"].to_numpy() - ref[:, 0], np.sqrt(b["var_x"])),
        "pose fix: y (m)": (b["y"].to_numpy() - ref[:, 1], np.sqrt(b["var_y"])),
        "pose fix: heading (deg)": (
            np.degrees(wrap_angle(b["theta"].to_numpy() - ref[:, 2])),
            np.degrees(np.sqrt(b["var_theta"])),
        ),
    }
    rows = {
        name: {
            "robust_std": _robust_std(e[keep]),
            "rms": float(np.sqrt(np.mean(e[keep] ** 2))),
            "stated_std": float(np.median(np.asarray(s)[keep])),
        }
        for name, (e, s) in errors.items()
    }
    return pd.DataFrame(rows).T


def fix_offset_from_reference(log: Log) -> dict:
    """Where ``log``'s beacon fixes sit relative to its reference pose, in the
    reference's own frame: median forward and left offset (m) and heading offset (rad)
    over the scored rows (outside the jump spans), each fix against the nearest
    reference row in time.

    Near zero for a reference that follows the fix sensor's point (or a map built with
    the same mount the fixes assume); the sensor's lever arm for one that follows the base.
    """
    gt, b = log.ground_truth, log.beacon
    t_gt = gt["t"].to_numpy(dtype=float)
    t = b["t"].to_numpy(dtype=float)
    k = np.clip(np.searchsorted(t_gt, t), 1, len(t_gt) - 1)
    k -= (t - t_gt[k - 1]) < (t_gt[k] - t)
    ok = scored_mask(gt, t)
    ref = gt[["x", "y", "theta"]].to_numpy(dtype=float)[k][ok]
    fx = b[["x", "y", "theta"]].to_numpy(dtype=float)[ok]
    c, s = np.cos(ref[:, 2]), np.sin(ref[:, 2])
    dx, dy = fx[:, 0] - ref[:, 0], fx[:, 1] - ref[:, 1]
    return {
        "forward_m": float(np.median(c * dx + s * dy)),
        "left_m": float(np.median(-s * dx + c * dy)),
        "heading_rad": float(np.median(wrap_angle(fx[:, 2] - ref[:, 2]))),
        "fixes": int(ok.sum()),
    }


def reference_std_m(ground_truth: pd.DataFrame, estimate: pd.DataFrame, dof: int = 3) -> float:
    """Position error std (m, per axis) a reference would need for the NEES to average ``dof``.

    Against a reference that errs itself (a SLAM pose), a NEES above 3 blames the filter
    for the reference's error too. Adding ``s^2`` to the estimate's x and y variances and
    solving for the mean NEES (scored rows) to equal ``dof`` says how large that error
    would have to be; NaN when even the heading alone exceeds it, 0 when none is needed.
    """
    from scipy.optimize import brentq

    a = associate(ground_truth, estimate)
    ok = np.isfinite(a.cov).all(axis=(1, 2)) & scored_mask(ground_truth, a.t_s)
    e = np.column_stack([a.estimate[:, :2] - a.truth[:, :2], a.heading_error_rad])[ok]
    P = a.cov[ok]

    def excess(s: float) -> float:
        Q = P.copy()
        Q[:, 0, 0] += s * s
        Q[:, 1, 1] += s * s
        return float(np.mean(np.einsum("ni,ni->n", e, np.linalg.solve(Q, e[..., None])[..., 0])))

    if excess(0.0) <= dof:
        return 0.0
    hi = 10.0 * float(np.sqrt(np.mean(e[:, :2] ** 2)))
    if excess(hi) > dof:
        return math.nan
    return float(brentq(lambda s: excess(s) - dof, 0.0, hi, xtol=1e-4))


def reference_vs_dead_reckoning(
    ground_truth: pd.DataFrame, track: pd.DataFrame, lags=(1, 2, 4, 8, 16)
) -> pd.DataFrame:
    """How a reference pose moves against dead reckoning over a few of its samples.

    Over ``lag`` reference samples, both displacements are taken in the body frame at the
    start (dead reckoning ``track`` interpolated to the reference's times), on scored rows
    only (:func:`scored_mask`). Over short lags dead reckoning barely drifts, so their
    difference is the reference's own motion error: white jitter shows in the robust
    spread (1.4826 MAD) at the shortest lag, corrections applied in steps (a SLAM pose
    that moves with the odometry between map updates) only in the RMS. One row per lag:
    ``lag_s`` (median spacing times lag), robust std and RMS along and across the track (m).
    """
    tg = ground_truth["t"].to_numpy(dtype=float)
    keep = scored_mask(ground_truth, tg)
    o = _pose_at(track, tg)
    g = ground_truth[["x", "y"]].to_numpy(dtype=float)
    g_th = np.unwrap(ground_truth["theta"].to_numpy(dtype=float))
    step = float(np.median(np.diff(tg)))
    rows = []
    for lag in lags:
        i = np.arange(len(tg) - lag)
        j = i + lag
        ok = keep[i] & keep[j]
        d = _rotate(-g_th[i], g[j] - g[i]) - _rotate(-o[i, 2], o[j, :2] - o[i, :2])
        d = d[ok]
        rows.append(
            {
                "lag_s": lag * step,
                "robust_std_along_m": _robust_std(d[:, 0]),
                "robust_std_across_m": _robust_std(d[:, 1]),
                "rms_along_m": float(np.sqrt(np.mean(d[:, 0] ** 2))),
                "rms_across_m": float(np.sqrt(np.mean(d[:, 1] ** 2))),
            }
        )
    return pd.DataFrame(rows)


def plot_trajectories(ax, result: Analysis, title: str = "") -> None:
    """Reference (grey) and every estimate of ``result`` on ``ax``, metres, equal axes."""
    gt = result.log.ground_truth
    if gt is not None:
        ax.plot(gt["x"], gt["y"], "k-", lw=2.5, alpha=0.35, label="reference")
    for name, est in result.estimates.items():
        ax.plot(est["x"], est["y"], lw=0.9, label=name)
    ax.set(xlabel="x (m)", ylabel="y (m)", title=title)
    ax.set_aspect("equal", adjustable="datalim")
    _legend_outside(ax)


def plot_errors(ax, result: Analysis, title: str = "") -> None:
    """Position error of every estimate against time (scored rows only), log scale."""
    gt = result.log.ground_truth
    for name, est in result.estimates.items():
        a = associate(gt, est)
        err = np.where(scored_mask(gt, a.t_s), a.position_error_m, np.nan)
        ax.plot(a.t_s - a.t_s[0], err, lw=0.7, label=name)
    ax.set(xlabel="time (s)", ylabel="position error (m)", yscale="log", title=title)
    _legend_outside(ax)


def _legend_outside(ax) -> None:
    """The legend right of ``ax``: it hides no data, and matplotlib need not search the
    axes for the emptiest corner (``loc="best"``), which on 20-minute logs, tens of
    thousands of points a line, took seconds a figure."""
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)


SUMMARY_HEADERS = {
    "log": "log",
    "method": "method",
    "status": "status",
    "duration_s": "duration (s)",
    "distance_m": "distance (m)",
    "ate_m": "ATE (m)",
    "rpe_m": "RPE over 1 s (m)",
    "rpe_deg": "RPE over 1 s (deg)",
    "nees_mean": "mean NEES",
    "final_error_m": "final error (m)",
}
"""Columns of the batch summary shown in the page's table, under these headers."""


def write_summary_report(batch_dir: str | Path, out: str | Path | None = None) -> Path:
    """One self-contained HTML page on a batch's ``summary.csv``; default ``DIR/summary.html``.

    The table of every log, the error and the NEES per scored log (:mod:`indoorloc.plots.batch`,
    inline SVG), and the logs that failed with their errors. Loads nothing from the network.
    """
    import html

    from .experiments.batch_logs import read_summary
    from .plots import batch as batch_plots
    from .plots.tables import table

    summary = read_summary(batch_dir)
    out = Path(out) if out is not None else Path(batch_dir) / "summary.html"
    failed = summary[summary["status"] != "ok"]
    scored = summary[(summary["status"] == "ok") & np.isfinite(summary["ate_m"])]
    parts = [
        f"<h1>Batch summary: {html.escape(str(batch_dir))}</h1>",
        f"<p>{len(summary)} logs: {len(summary) - len(failed)} ok ({len(scored)} scored "
        f"against a reference), {len(failed)} failed.</p>",
        table(summary, SUMMARY_HEADERS, index=False).to_html(),
    ]
    for column, plot in (
        ("ate_m", batch_plots.errors_per_log),
        ("nees_mean", batch_plots.nees_per_log),
    ):
        if np.isfinite(summary.loc[summary["status"] == "ok", column]).any():
            parts.append(_svg(plot(summary)))
    if len(failed):
        parts += [
            "<h2>Failed logs</h2>",
            failed[["log", "error"]].to_html(index=False, border=0),
        ]
    page = "\n".join(
        [
            "<!DOCTYPE html>",
            '<html><head><meta charset="utf-8"><title>Batch summary</title>',
            f"<style>{SUMMARY_CSS}</style></head><body>",
            *parts,
            "</body></html>",
        ]
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(page, encoding="utf-8")
    return out


SUMMARY_CSS = (
    "body{font-family:sans-serif;max-width:60em;margin:2em auto}"
    "table{border-collapse:collapse}th,td{padding:2px 8px;text-align:right}"
    "td:first-child,th:first-child{text-align:left}tr:nth-child(even){background:#f3f3f3}"
)


def _svg(fig) -> str:
    import io

    buf = io.StringIO()
    fig.savefig(buf, format="svg")
    text = buf.getvalue()
    return text[text.index("<svg") :]  # inline: drop the XML declaration and doctype
