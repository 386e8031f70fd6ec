"""The chapter "The whole log at once": a filter, its RTS smoother, the batch factor graph
and iSAM2 side by side on one log (accuracy, NEES, run time)."""

from __future__ import annotations

import math
import time

import numpy as np
import pandas as pd

from ..evaluation import associate, evaluate
from ..fusion import localize, make
from ..fusion.smoother import smooth
from ..logs import Log
from ..report import _score, reported_track, scored_mask

__all__ = ["METHODS", "compare", "error_by_fix_gap", "final_std_pct", "simulated_speed_scale"]

METHODS = ("ekf", "ekf+rts", "smoother", "isam2")
"""The online filter, its RTS smoother, the batch graph, the incremental graph."""


def compare(log: Log, methods=METHODS, options: dict | None = None) -> dict:
    """Each method's estimate over ``log``, its scores against the log's reference (as
    :func:`~indoorloc.report.analyse` scores) and its run time (s, and microseconds per
    message of the log).

    ``ekf+rts`` is :func:`~indoorloc.fusion.smoother.smooth` on ``ekf`` (the filter run
    again with its steps recorded, so its time is the filter's and the backward pass's);
    ``options`` are keyword arguments of
    :func:`~indoorloc.fusion.make` per method.
    """
    opts = options or {}
    n_msgs = sum(len(f) for s, f in log.streams.items() if s not in ("ground_truth", "landmarks"))
    estimates, rows, filters = {}, {}, {}
    for m in methods:
        tic = time.perf_counter()
        if m == "ekf+rts":
            est = smooth(log, "ekf", **opts.get("ekf", {}))
        else:
            filters[m] = make(m, log, **opts.get(m, {}))
            est = localize(log, filters[m])
        run_s = time.perf_counter() - tic
        # scored as the real-robots chapter scores: at the point the reference follows,
        # outside the spans where a SLAM reference jumps
        r = _score(log.ground_truth, reported_track(log, est))
        estimates[m] = est
        rows[m] = {
            "ATE (m)": r["ate_rmse_m"],
            "final error (% of distance)": r["error_pct_final"],
            "mean NEES (3 if consistent)": r["nees_mean"],
            "run time (s)": run_s,
            "time per message (µs)": 1e6 * run_s / max(n_msgs, 1),
        }
    return {"estimates": estimates, "table": pd.DataFrame(rows).T, "filters": filters}


def simulated_speed_scale(log: Log) -> float:
    """The speed scale a simulated log's wheels truly have: the simulated robot's mean
    wheel diameter (``[source.robot_true]``) over the one its ``[robot]`` table states,
    which the odometry assumes. What the graph's speed scale would find from perfect
    fixes."""
    true = log.meta["source"]["robot_true"]
    mean = 0.5 * (true["wheel_diameter_left_m"] + true["wheel_diameter_right_m"])
    return mean / float(log.meta["robot"]["wheel_diameter_m"])


def final_std_pct(log: Log, estimate: pd.DataFrame) -> float:
    """The estimate's own position std at its last instant, ``sqrt(P_xx + P_yy)``, in
    per cent of the distance travelled (the scale the final error is read on): an
    estimate that is consistent ends within it about two times in three."""
    last = estimate.iloc[-1]
    sd = math.sqrt(float(last["cov_xx"]) + float(last["cov_yy"]))
    return 100.0 * sd / evaluate(log.ground_truth, estimate)["distance_m"]


def error_by_fix_gap(log: Log, estimate: pd.DataFrame, gap_s: float) -> dict:
    """Where an estimate of the base makes its error, scored as :func:`compare` scores
    (at the point the reference follows, outside its jumps): the ATE (m) of the instants
    within ``gap_s`` of a beacon fix (``near``) and farther (``far``, dead reckoning
    between fixes), and the far instants' shares of the time and of the squared error."""
    a = associate(log.ground_truth, reported_track(log, estimate))
    keep = scored_mask(log.ground_truth, a.t_s)
    t, e2 = a.t_s[keep], a.position_error_m[keep] ** 2
    tb = np.sort(log.streams["beacon"]["t"].to_numpy(dtype=float))
    i = np.searchsorted(tb, t)
    before, after = tb[np.clip(i - 1, 0, len(tb) - 1)], tb[np.clip(i, 0, len(tb) - 1)]
    far = np.minimum(np.abs(t - before), np.abs(after - t)) > gap_s
    rms = lambda m: float(np.sqrt(e2[m].mean())) if m.any() else math.nan  # noqa: E731
    return {
        "near_ate_m": rms(~far),
        "far_ate_m": rms(far),
        "far_time_share": float(far.mean()),
        "far_error_share": float(e2[far].sum() / e2.sum()),
    }
