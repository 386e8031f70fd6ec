"""The public real-robot logs at a glance, and dead reckoning on them against their references.

What each imported log holds (streams, rows, duration, what its importer did); where a
log has a reference, how far plain dead reckoning (``odometry``, thesis Eq. 1-7) drifts
from it: MRCLAM Dataset 4 Robot 3 against Vicon (Leung et al. 2011), ENMT482 against its
SLAM pose (which jumps, so its numbers bound the reference's error as much as ours);
where a log has a gyro, how its yaw rate compares with the wheels' (all there is to say
without a reference); and what each log's preparation for the filters estimated from
the log itself (:func:`indoorloc.report.prepare`: MRCLAM's command delay and scales,
ENMT482's camera mount).
The logs come from :mod:`indoorloc.datasets` (sha256-checked; ``INDOORLOC_DATA_DIR``).
"""

from __future__ import annotations

import numpy as np

from .. import datasets
from ..evaluation import associate, evaluate, json_safe, rpe
from ..fusion import localize
from ..logs import Log
from . import register

__all__ = ["dead_reckoning", "gyro_vs_wheels", "log_summary", "real_logs_summary"]

REFERENCED = {"mrclam-ds4-robot3": "Vicon", "enmt482": "SLAM"}
"""Logs with a reference pose, and what it is."""


def log_summary(log: Log) -> dict:
    """Rows per stream, time covered and the importer's provenance of one log."""
    motion = log.odometry if log.odometry is not None else log.wheels
    src = log.meta.get("source", {})
    return {
        "dataset": src.get("dataset"),
        "citation": src.get("citation"),
        "rows": {name: len(frame) for name, frame in log.streams.items()},
        "duration_s": float(motion["t"].iloc[-1] - motion["t"].iloc[0]),
        "notes": list(src.get("notes", [])),
        **{k: v for k, v in src.items() if k.startswith("sightings_") or k == "reference_jumps"},
    }


def dead_reckoning(log: Log) -> dict:
    """ATE, RPE over 1 s and error % of distance of uncalibrated odometry against the
    log's reference, started from the reference's first pose."""
    est = localize(log, "odometry")
    scores = evaluate(log.ground_truth, est)
    scores["rpe_1s"] = rpe(associate(log.ground_truth, est), delta_s=1.0)
    return scores


def gyro_vs_wheels(log: Log) -> dict:
    """How the gyro's yaw rate compares with the wheels' on a log without a reference.

    ``scale`` is the least-squares slope of the gyro (less its bias, the mean over rows
    where the wheels stand still, if any) against the wheel yaw rate of the log's
    nominal robot: 1 for a rigid, non-slipping differential drive; below 1 when the
    wheels overstate the turns, as skid steering does. ``effective_wheelbase_m`` is
    the track that would make the wheels agree with the gyro.
    """
    g = log.gyro
    if log.odometry is not None:
        t, w = log.odometry["t"].to_numpy(), log.odometry["omega"].to_numpy()
        still = (log.odometry["v"].to_numpy() == 0) & (w == 0)
        wheelbase_m = None
    else:
        robot, wh = log.robot, log.wheels
        dl = np.diff(wh["ticks_left"].to_numpy()) * robot.metres_per_tick_left
        dr = np.diff(wh["ticks_right"].to_numpy()) * robot.metres_per_tick_right
        dt = np.diff(wh["t"].to_numpy())
        t = wh["t"].to_numpy()[1:] - dt / 2  # rate over each interval, at its middle
        w = (dr - dl) / robot.wheelbase_m / dt
        still = (dl == 0) & (dr == 0)
        wheelbase_m = robot.wheelbase_m
    gyro = np.interp(t, g["t"].to_numpy(), g["omega_z"].to_numpy())
    bias = float(gyro[still].mean()) if still.any() else None
    y = gyro - (bias or 0.0)
    scale = float(np.dot(w, y) / np.dot(w, w))
    out = {
        "scale": scale,
        "correlation": float(np.corrcoef(w, y)[0, 1]),
        "gyro_bias_rad_s": bias,
        "stationary_rows": int(still.sum()),
    }
    if wheelbase_m is not None:
        out["effective_wheelbase_m"] = wheelbase_m / scale
    return out


@register("real-logs-summary", "public real-robot logs: contents and dead-reckoning drift")
def real_logs_summary(seed: int = 0, seeds: int = 1, quick: bool = False) -> dict:
    from ..report import prepare

    names = ["mrclam-ds4-robot3"] if quick else list(datasets.LOGS)
    result: dict = {"logs": {}, "dead_reckoning": {}, "gyro_vs_wheels": {}, "prepared": {}}
    for name in names:
        log = datasets.load_log(name)
        result["logs"][name] = log_summary(log)
        if log.gyro is not None:
            result["gyro_vs_wheels"][name] = gyro_vs_wheels(log)
        _, done = prepare(log)
        if done:
            result["prepared"][name] = done
        if name in REFERENCED:
            result["dead_reckoning"][name] = {
                "reference": REFERENCED[name],
                **dead_reckoning(log),
            }
    return json_safe(result)
