"""The thesis's estimators on the simulated lab (Sec. 4.6-4.9): the chapters'
"Kalman filtering and gyrodometry" and "Fusing Northstar: methods one and two".

Every run follows the thesis's order of work: first calibrate (Sec. 4.2-4.3), then
localize. The calibration is done the thesis's way on the same simulated robot:

- epsilon (Eq. 8) from ten on-the-spot turns read off a protractor (1 deg reading
  error), in a separate session, with :func:`indoorloc.calibration.procedures.
  protractor_turns` and the least-squares fit of :mod:`indoorloc.calibration.epsilon`;
- the gyro bias as the mean of the gyro while the robot stands still, from the
  log's own stationary stretches (the gyro's bias is drawn anew at every power-on,
  so it must be measured in the same session; the thesis's 20 s stops give plenty).

The thesis applies epsilon only (equal wheel radii assumed, Sec. 4.2), so ``c_left`` and
``c_right`` stay 1 there. :func:`full_calibration` is ours: the same, plus the
odometry's distance scale from straight runs over a measured 3 m line
(:mod:`indoorloc.calibration.distance`), which the thesis's procedure cannot see.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pandas as pd

from ..calibration.epsilon import epsilon_least_squares
from ..calibration.gyro import bias_from_stationary, stationary_mask
from ..evaluation import error_pct_at_stops, evaluate, json_safe
from ..fusion import localize
from ..fusion.odometry import Calibration
from ..logs import Log
from . import register

__all__ = [
    "THESIS_METHODS",
    "THESIS_TABLE3_PCT",
    "calibrated",
    "full_calibration",
    "run_methods",
    "score",
    "simulated_run",
    "thesis_calibration",
    "with_wheel_slip",
]

THESIS_METHODS = (
    "odometry",
    "calibrated_odometry",
    "gyrodometry",
    "gyrodometry_switching",
    "northstar",
    "method1",
    "method2",
)

THESIS_TABLE3_PCT = {
    "experiment1": {
        "odometry": (5.5, 8.0),
        "gyrodometry": (4.5, 5.0),
        "northstar": (3.0, 4.0),
        "method1": (3.5, 4.5),
        "method2": (3.0, 4.0),
    },
    "experiment2": {
        "odometry": (5.5, 15.0),
        "gyrodometry": (5.5, 6.5),
        "northstar": (4.5, 10.0),
        "method1": (4.5, 6.5),
        "method2": (4.0, 4.5),
    },
}
"""Table 3 of the thesis: error % of distance (Eq. 27), min and max, per method.
Northstar in experiment 1 is "3-4 % within 2 m" (10 % at 3 m)."""

THESIS_GYRODOMETRY_PCT = (4.5, 6.5)
"""Sec. 4.6.1: "the Gyrodometry method can produce 4.5 % - 6.5 % error"."""

PROTRACTOR_TURNS_RAD = tuple(
    math.radians(a) for a in (90, -90, 180, -180, 90, -90, 45, -45, 360, -360)
)
"""The ten calibration turns (the thesis says ten readings; it does not list the angles)."""
PROTRACTOR_STD_RAD = math.radians(1.0)
"""Reading error of a plastic protractor."""


STILL_SPEED_M_S = 0.002
"""Wheel speed below which the robot counts as standing still: far below any driven
speed, above the encoder jitter of a parked robot in the physics engine."""


def thesis_calibration(log: Log, seed: int = 0) -> Calibration:
    """epsilon from ten protractor turns of the same true robot; gyro bias from the log."""
    from ..calibration.procedures import protractor_turns
    from ..robot import DiffDriveParams

    nominal = log.robot
    true = DiffDriveParams.from_dict(log.meta["source"]["robot_true"])
    odo, ref = protractor_turns(
        true, nominal, PROTRACTOR_TURNS_RAD, PROTRACTOR_STD_RAD, seed=seed + 1000
    )
    eps = epsilon_least_squares(odo, ref, PROTRACTOR_STD_RAD).epsilon
    return replace(gyro_bias_calibration(log), epsilon=eps)


def full_calibration(log: Log, seed: int = 0) -> Calibration:
    """:func:`thesis_calibration` plus the distance scale from three runs of a ruled line.

    The scale ``c`` goes to both wheels; epsilon is multiplied by it too, because the
    protractor fitted epsilon to turns computed with the nominal wheels, and a turn on
    the spot is wheel travel over ``D epsilon`` (Eq. 8).
    """
    from ..calibration.distance import distance_scale
    from ..calibration.procedures import RULER_STD_M, ruled_line
    from ..robot import DiffDriveParams

    thesis = thesis_calibration(log, seed)
    true = DiffDriveParams.from_dict(log.meta["source"]["robot_true"])
    odo, ruler = ruled_line(true, log.robot, seed=seed + 2000)
    c = distance_scale(odo, ruler, RULER_STD_M).scale
    return replace(thesis, epsilon=thesis.epsilon * c, c_left=c, c_right=c)


def gyro_bias_calibration(log: Log) -> Calibration:
    """The gyro's mean while the wheels stand still (thesis Sec. 4.3), as a calibration."""
    w = log.wheels
    dt = np.diff(w["t"].to_numpy(dtype=float))
    wheel_speed = [
        np.abs(np.diff(w[c].to_numpy(dtype=float))) * m / dt
        for c, m in (
            ("ticks_left", log.robot.metres_per_tick_left),
            ("ticks_right", log.robot.metres_per_tick_right),
        )
    ]
    moving = np.concatenate([[True], np.maximum(*wheel_speed) > STILL_SPEED_M_S])
    g = log.gyro
    still = stationary_mask(g["t"], w["t"], moving)
    if still.sum() < 2:
        raise ValueError("the log has no stationary stretch to measure the gyro bias on")
    est = bias_from_stationary(g["t"][still], g["omega_z"][still])
    return Calibration(gyro_bias_rad_s=est.bias_rad_s)


def calibrated(log: Log, calibration: Calibration) -> Log:
    """A copy of ``log`` whose ``meta.toml`` carries ``[calibration]``."""
    return Log({**log.meta, "calibration": calibration.to_meta()}, dict(log.streams), log.path)


def with_wheel_slip(log: Log, t_s: float, extra_right_m: float) -> Log:
    """A copy of ``log`` whose right encoder counts ``extra_right_m`` more at ``t_s``.

    Positive: the wheel spins on a bump or a slippery spot (the encoder turns, the robot
    does not); negative: it skids (the robot moves, the wheel does not turn). Either is
    a non-systematic error of thesis Sec. 2.1.2.1 that the gyro does not see. Only
    wheels.csv changes; the odometry stream, computed from it on the robot, is dropped.
    """
    w = log.wheels.copy()
    ticks = round(extra_right_m / log.robot.metres_per_tick_right)
    w.loc[w["t"] >= t_s, "ticks_right"] += ticks
    streams = {k: v for k, v in log.streams.items() if k != "odometry"}
    streams["wheels"] = w
    return Log(dict(log.meta), streams, log.path)


def simulated_run(scenario: str, seed: int = 0) -> Log:
    """A scenario driven in the kinematic twin, calibrated the thesis's way."""
    from ..simulation.scenarios import run_scenario

    log = run_scenario(scenario, seed=seed, engine="kinematic")
    return calibrated(log, thesis_calibration(log, seed))


def run_methods(log: Log, methods=THESIS_METHODS, **kwargs) -> dict[str, pd.DataFrame]:
    """Each method's estimate over ``log``."""
    return {m: localize(log, m, **kwargs.get(m, {})) for m in methods}


def score(log: Log, estimates: dict[str, pd.DataFrame]) -> dict:
    """Per method: :func:`~indoorloc.evaluation.evaluate`, and Eq. 27 at the stops.

    ``stops_pct`` is the stricter reading of the thesis's measure: the error % of
    distance at the end of every stop (min, mean, max), the robot standing on a measured
    mark. ``end_pct`` is the thesis's own reading (chapter "Experiments and results"):
    Eq. 27 once per run, at its last stop.
    """
    out = {}
    for name, est in estimates.items():
        r = evaluate(log.ground_truth, est)
        stops = error_pct_at_stops(log.ground_truth, est)
        pct = stops["error_pct"].to_numpy()
        r["stops_pct"] = {
            "min": float(pct.min()) if pct.size else math.nan,
            "mean": float(pct.mean()) if pct.size else math.nan,
            "max": float(pct.max()) if pct.size else math.nan,
            "n": int(pct.size),
        }
        r["end_pct"] = float(pct[-1]) if pct.size else math.nan
        out[name] = r
    return out


def _summary(scores: list[dict]) -> dict:
    """Mean over seeds of every number in the per-method scores."""
    out = {}
    for m in scores[0]:
        s0 = scores[0][m]
        out[m] = {
            k: (
                {kk: float(np.mean([s[m][k][kk] for s in scores])) for kk in v}
                if isinstance(v, dict)
                else float(np.mean([s[m][k] for s in scores]))
            )
            for k, v in s0.items()
        }
    return out


@register("fusion-gyrodometry", "odometry, Kalman and switching gyrodometry on experiment 2")
def gyrodometry_experiment(seed: int = 0, seeds: int = 1, quick: bool = False) -> dict:
    """Odometry against gyrodometry, and a wheel slip that only the gyro sees."""
    methods = ("odometry", "calibrated_odometry", "gyrodometry", "gyrodometry_switching")
    scenario = "exp1-y" if quick else "exp2"
    runs, slips = [], []
    for s in range(seed, seed + seeds):
        log = simulated_run(scenario, s)
        runs.append(score(log, run_methods(log, methods)))
        t_slip = float(log.wheels["t"].iloc[len(log.wheels) // 3])
        slipped = with_wheel_slip(log, t_slip, -0.02)
        slips.append(score(slipped, run_methods(slipped, methods)))
    return json_safe(
        {
            "scenario": scenario,
            "seeds": seeds,
            "thesis_gyrodometry_pct": list(THESIS_GYRODOMETRY_PCT),
            "scores": _summary(runs),
            "with_slip": _summary(slips),
        }
    )


@register("fusion-thesis-methods", "the thesis's five methods on experiments 1 and 2 (Table 3)")
def thesis_methods_experiment(seed: int = 0, seeds: int = 1, quick: bool = False) -> dict:
    """Table 3's methods on the simulated experiments, Eq. 27 at the stops."""
    scenarios = {"experiment1": "exp1-y", "experiment2": "exp1-x" if quick else "exp2"}
    out = {
        "seeds": seeds,
        "thesis": {e: {m: list(r) for m, r in t.items()} for e, t in THESIS_TABLE3_PCT.items()},
    }
    for exp, scenario in scenarios.items():
        runs = []
        for s in range(seed, seed + seeds):
            log = simulated_run(scenario, s)
            runs.append(score(log, run_methods(log)))
        out[exp] = {"scenario": scenario, "scores": _summary(runs)}
    return json_safe(out)
