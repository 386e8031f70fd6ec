"""How good is an estimate: errors against a log's ground truth.

Time association: the ground truth is the dense reference (the simulator writes it at
50 Hz), so it is interpolated at every time of the estimate (positions linearly, the
heading on its unwrapped curve); estimate rows outside the ground truth's time span are
dropped. The estimate is taken as it was at its own time stamps: an online estimate is
what the robot believed then, and nothing is interpolated between its rows.

Metrics
-------
ATE
    Root mean square of the position error over all associated rows (absolute
    trajectory error; no alignment, since every method starts from the surveyed home
    pose, as in the thesis).
RPE
    Error of the relative motion over a fixed time lag :func:`rpe`.
Error % of distance (thesis Eq. 27)
    ``100 |actual - estimated| / distance travelled``, the distance being the length of
    the true path since the first associated time. ``final`` uses the last row;
    ``mean`` averages the ratio over rows after at least ``min_distance_m`` of travel
    (below that the ratio divides by almost nothing). :func:`error_pct_at_stops` gives
    the thesis's own sampling: the ratio at the end of each stop.
NEES
    ``e^T P^-1 e`` with the pose error ``e`` (heading wrapped) and the estimate's pose
    covariance, averaged over rows that have one; a consistent filter averages 3.
Log score
    The negative log-likelihood of the reference pose under the estimate's Gaussian,
    ``(NEES + log det(2 pi P)) / 2`` per row (:func:`log_score`): a proper scoring rule
    (Gneiting and Raftery 2007), lowest in expectation for the filter whose mean and
    covariance are both right, so it can choose between settings where ATE (which ignores
    the covariance) and NEES (which rewards a covariance that is merely large) cannot.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from .fusion.base import COV_COLUMNS
from .geometry import relative, wrap_angle

__all__ = [
    "MIN_DISTANCE_M",
    "Association",
    "associate",
    "block_bootstrap_mean",
    "error_by_distance",
    "error_pct_at_stops",
    "evaluate",
    "json_safe",
    "log_score",
    "nees",
    "rpe",
]

MIN_DISTANCE_M = 0.25
"""Travel before the mean error % counts a row: the thesis's 25 cm step (Sec. 4.9.2)."""

POSE_COLUMNS = ("t", "x", "y", "theta")


@dataclass(frozen=True)
class Association:
    """An estimate and the ground truth at the same times."""

    t_s: np.ndarray
    estimate: np.ndarray
    """(N, 3) estimated poses."""
    truth: np.ndarray
    """(N, 3) true poses interpolated at ``t_s``."""
    cov: np.ndarray
    """(N, 3, 3) estimated pose covariance (NaN where the estimate keeps none)."""
    distance_m: np.ndarray
    """(N,) length of the true path from ``t_s[0]`` to each time."""

    @property
    def position_error_m(self) -> np.ndarray:
        return np.hypot(*(self.estimate[:, :2] - self.truth[:, :2]).T)

    @property
    def heading_error_rad(self) -> np.ndarray:
        return wrap_angle(self.estimate[:, 2] - self.truth[:, 2])


def _check_frame(frame: pd.DataFrame, what: str, columns=POSE_COLUMNS) -> None:
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        raise ValueError(f"{what}: missing column(s) {', '.join(missing)}")
    if not len(frame):
        raise ValueError(f"{what}: no rows")
    t = frame["t"].to_numpy(dtype=float)
    bad = np.flatnonzero(~np.isfinite(frame[list(POSE_COLUMNS)].to_numpy(dtype=float)).all(1))
    if bad.size:
        raise ValueError(f"{what}: line {bad[0] + 2}: non-finite t, x, y or theta")
    back = np.flatnonzero(np.diff(t) < 0)
    if back.size:
        raise ValueError(f"{what}: line {back[0] + 3}: t goes backwards")


def associate(ground_truth: pd.DataFrame, estimate: pd.DataFrame) -> Association:
    """Interpolate ``ground_truth`` at the times of ``estimate`` (module docstring)."""
    _check_frame(ground_truth, "ground truth")
    _check_frame(estimate, "estimate")
    tg = ground_truth["t"].to_numpy(dtype=float)
    te = estimate["t"].to_numpy(dtype=float)
    keep = (te >= tg[0]) & (te <= tg[-1])
    if not keep.any():
        raise ValueError(
            f"estimate ({te[0]:.3f}..{te[-1]:.3f} s) and ground truth "
            f"({tg[0]:.3f}..{tg[-1]:.3f} s) do not overlap in time"
        )
    te = te[keep]
    g = ground_truth[["x", "y", "theta"]].to_numpy(dtype=float)
    truth = np.column_stack(
        [
            np.interp(te, tg, g[:, 0]),
            np.interp(te, tg, g[:, 1]),
            wrap_angle(np.interp(te, tg, np.unwrap(g[:, 2]))),
        ]
    )
    path = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(g[:, :2], axis=0).T))])
    along = np.interp(te, tg, path)
    est = estimate.loc[keep]
    if all(c in est.columns for c in COV_COLUMNS):
        xx, xy, xt, yy, yt, tt = (est[c].to_numpy(dtype=float) for c in COV_COLUMNS)
        cov = np.stack(
            [np.stack([xx, xy, xt], -1), np.stack([xy, yy, yt], -1), np.stack([xt, yt, tt], -1)],
            axis=1,
        )
    else:
        cov = np.full((len(te), 3, 3), np.nan)
    return Association(
        t_s=te,
        estimate=est[["x", "y", "theta"]].to_numpy(dtype=float),
        truth=truth,
        cov=cov,
        distance_m=along - along[0],
    )


def nees(assoc: Association) -> np.ndarray:
    """Normalised estimation error squared of every row with a usable covariance."""
    ok = np.isfinite(assoc.cov).all(axis=(1, 2))
    e = np.column_stack(
        [assoc.estimate[:, :2] - assoc.truth[:, :2], assoc.heading_error_rad[:, None]]
    )[ok]
    if not ok.any():
        return np.empty(0)
    return np.einsum("ni,ni->n", e, np.linalg.solve(assoc.cov[ok], e[..., None])[..., 0])


def log_score(assoc: Association) -> np.ndarray:
    """Negative log-likelihood (nats) of each row's reference pose under the estimate's
    Gaussian, ``(e^T P^-1 e + log det(2 pi P)) / 2``, for the rows :func:`nees` scores.

    Lower is better. A covariance too small pays through the NEES term, one too large
    through the determinant; the mean over rows is minimised, in expectation, by the
    true error distribution (a proper scoring rule).
    """
    ok = np.isfinite(assoc.cov).all(axis=(1, 2))
    if not ok.any():
        return np.empty(0)
    _, logdet = np.linalg.slogdet(2.0 * np.pi * assoc.cov[ok])
    return 0.5 * (nees(assoc) + logdet)


def block_bootstrap_mean(
    values: np.ndarray, t_s: np.ndarray, block_s: float = 30.0, boot: int = 2000, seed: int = 0
) -> tuple[float, float]:
    """95 % interval of the mean of ``values`` (one per row at times ``t_s``) for rows
    whose errors are correlated in time: the rows are cut into ``block_s`` blocks and the
    blocks resampled ``boot`` times (``seed`` fixed), each draw the mean of its rows.

    A filter's NEES of one row is much like the next row's, so resampling single rows
    (``scipy.stats.bootstrap``) would give an interval far too narrow; SciPy has no block
    bootstrap, hence this one. The block should be longer than the errors' memory (a
    landmark gap, a marker in view): ENMT482's and MRCLAM's are under 30 s.
    """
    v, t = np.asarray(values, dtype=float), np.asarray(t_s, dtype=float)
    block = np.floor((t - t.min()) / block_s).astype(int)
    ids, inverse = np.unique(block, return_inverse=True)
    sums = np.bincount(inverse, weights=v)
    counts = np.bincount(inverse).astype(float)
    draws = np.random.default_rng(seed).integers(len(ids), size=(boot, len(ids)))
    means = sums[draws].sum(axis=1) / counts[draws].sum(axis=1)
    low, high = np.percentile(means, [2.5, 97.5])
    return float(low), float(high)


def rpe(assoc: Association, delta_s: float = 1.0) -> dict:
    """Relative pose error over a lag of ``delta_s``: RMS translation (m) and rotation (rad).

    Pairs each row with the first row at least ``delta_s`` later; the error is the
    true relative motion compared with the estimated one, in the first pose's frame.
    """
    if not delta_s > 0:
        raise ValueError(f"delta_s must be positive, found {delta_s!r}")
    j = np.searchsorted(assoc.t_s, assoc.t_s + delta_s - 1e-9)
    i = np.flatnonzero(j < len(assoc.t_s))
    if not i.size:
        return {"trans_rmse_m": math.nan, "rot_rmse_rad": math.nan, "pairs": 0}
    j = j[i]
    d = relative(
        relative(assoc.truth[i], assoc.truth[j]), relative(assoc.estimate[i], assoc.estimate[j])
    )
    return {
        "trans_rmse_m": float(np.sqrt(np.mean(d[:, 0] ** 2 + d[:, 1] ** 2))),
        "rot_rmse_rad": float(np.sqrt(np.mean(d[:, 2] ** 2))),
        "pairs": int(i.size),
    }


def evaluate(
    ground_truth: pd.DataFrame, estimate: pd.DataFrame, min_distance_m: float = MIN_DISTANCE_M
) -> dict:
    """The numbers of ``indoorloc evaluate --json`` (keys as in the module docstring)."""
    a = associate(ground_truth, estimate)
    err = a.position_error_m
    dist = float(a.distance_m[-1])
    far = a.distance_m >= min_distance_m
    pct_final = 100.0 * err[-1] / dist if dist > 0 else math.nan
    pct_mean = float(np.mean(100.0 * err[far] / a.distance_m[far])) if far.any() else math.nan
    n = nees(a)
    return {
        "ate_rmse_m": float(np.sqrt(np.mean(err**2))),
        "final_error_m": float(err[-1]),
        "max_error_m": float(err.max()),
        "distance_m": dist,
        "error_pct_of_distance": {"final": float(pct_final), "mean": pct_mean},
        "heading_rmse_deg": float(np.degrees(np.sqrt(np.mean(a.heading_error_rad**2)))),
        "nees_mean": float(n.mean()) if n.size else math.nan,
    }


def error_pct_at_stops(
    ground_truth: pd.DataFrame,
    estimate: pd.DataFrame,
    min_stop_s: float = 1.0,
    max_speed_m_s: float = 0.005,
) -> pd.DataFrame:
    """Eq. 27 where the thesis measured it: at the end of every stop of the robot.

    A stop is a stretch of ground truth slower than ``max_speed_m_s`` lasting at least
    ``min_stop_s`` after some travel. Returns one row per stop: time, distance
    travelled, position error and error % of distance.
    """
    a = associate(ground_truth, estimate)
    tg = ground_truth["t"].to_numpy(dtype=float)
    g = ground_truth[["x", "y"]].to_numpy(dtype=float)
    speed = np.hypot(*np.diff(g, axis=0).T) / np.diff(tg)
    still = np.concatenate([speed < max_speed_m_s, [False]])
    edges = np.flatnonzero(np.diff(np.concatenate([[0], still.astype(int), [0]])))
    rows = []
    err = a.position_error_m
    for start, end in zip(edges[::2], edges[1::2], strict=True):
        t0, t1 = tg[start], tg[end - 1]
        if t1 - t0 < min_stop_s:
            continue
        k = np.searchsorted(a.t_s, t1, side="right") - 1
        if k < 0 or a.t_s[k] < t0 or a.distance_m[k] < MIN_DISTANCE_M / 2:
            continue
        rows.append((a.t_s[k], a.distance_m[k], err[k], 100.0 * err[k] / a.distance_m[k]))
    return pd.DataFrame(rows, columns=["t", "distance_m", "error_m", "error_pct"])


def error_by_distance(assoc: Association, edges_m, origin_xy=(0.0, 0.0)) -> pd.DataFrame:
    """Errors grouped by the true distance from ``origin_xy`` (Northstar's, Sec. 4.7).

    One row per bin ``[edges_m[i], edges_m[i + 1])`` that holds rows: its centre, the
    count, the median and 95th percentile of the position error (m) and of the absolute
    heading error (deg).
    """
    edges = np.asarray(edges_m, dtype=float)
    d = np.hypot(assoc.truth[:, 0] - origin_xy[0], assoc.truth[:, 1] - origin_xy[1])
    pos, head = assoc.position_error_m, np.degrees(np.abs(assoc.heading_error_rad))
    rows = []
    for lo, hi in itertools.pairwise(edges):
        m = (d >= lo) & (d < hi)
        if m.any():
            rows.append(
                (
                    0.5 * (lo + hi),
                    int(m.sum()),
                    float(np.median(pos[m])),
                    float(np.percentile(pos[m], 95)),
                    float(np.median(head[m])),
                    float(np.percentile(head[m], 95)),
                )
            )
    cols = ["distance_m", "n", "position_median_m", "position_p95_m"]
    return pd.DataFrame(rows, columns=[*cols, "heading_median_deg", "heading_p95_deg"])


def json_safe(obj):
    """Replace NaN and infinities by None, recursively (JSON has no NaN)."""
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj
