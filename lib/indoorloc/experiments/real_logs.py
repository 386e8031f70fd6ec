"""The public real-robot logs at a glance, and dead reckoning on them against their references.

What each imported log holds (streams, rows, duration, what its importer did) and, where a
log has a reference, how far plain dead reckoning (``odometry``, thesis Eq. 1-7) drifts
from it: MRCLAM Dataset 4 Robot 3 against Vicon (Leung et al. 2011), ENMT482 against its
SLAM pose (which jumps, so its numbers bound the reference's error as much as ours).
The logs come from :mod:`indoorloc.datasets` (sha256-checked; ``INDOORLOC_DATA_DIR``).
"""

from __future__ import annotations

from .. import datasets
from ..evaluation import associate, evaluate, json_safe, rpe
from ..fusion import localize
from ..logs import Log
from . import register

__all__ = ["dead_reckoning", "log_summary", "real_logs_summary"]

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


@register("real-logs-summary", "public real-robot logs: contents and dead-reckoning drift")
def real_logs_summary(seed: int = 0, seeds: int = 1, quick: bool = False) -> dict:
    names = ["mrclam-ds4-robot3"] if quick else list(datasets.LOGS)
    result: dict = {"logs": {}, "dead_reckoning": {}}
    for name in names:
        log = datasets.load_log(name)
        result["logs"][name] = log_summary(log)
        if name in REFERENCED:
            result["dead_reckoning"][name] = {
                "reference": REFERENCED[name],
                **dead_reckoning(log),
            }
    return json_safe(result)
