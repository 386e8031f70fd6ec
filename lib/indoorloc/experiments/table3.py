"""The thesis's two experiments in the simulated lab, over many seeds: Table 3 (Sec. 4.9).

Experiment 1 (Sec. 4.9.1, Fig. 33-40)
    The robot stops every 10 cm along the floor's y axis, x axis and 45 deg line (3 m
    each; scenarios ``exp1-y``, ``exp1-x``, ``exp1-diag`` of
    :mod:`indoorloc.simulation.scenarios`, driven on the truth as the thesis pushed its
    robot to ruled marks). At every stop each method gives 20 samples (the thesis's
    N-point window: 2 s at 10 Hz), whose mean and standard deviation are kept.
Experiment 2 (Sec. 4.9.2, Fig. 41)
    The robot drives itself: the go-to-pose controller (:mod:`indoorloc.navigation`)
    steers 25 cm steps with 20 s stops at 0.1 m/s along the stand-in for Fig. 41's path
    (:data:`~indoorloc.simulation.scenarios.EXP2_CORNERS`, inside 3 m x 3.5 m), on the
    pose from :data:`DRIVER` (the thesis's best method, method 2, online). Every
    method then replays the *same* log, so all are scored on the same sensor data.
    The loop is :func:`indoorloc.navigation.run_mission`'s, with each dwell simulated
    in one call (:func:`drive_mission`; same run, a fraction of the time). The
    methods of :data:`THINNED` are scored on experiment 2 only: our repair of a filter
    that treats Northstar's slowly varying bias as white noise (the bias as a state,
    and one fix per few centimetres of wheel travel, applied online in the filter:
    :attr:`~indoorloc.fusion.ekf.EKFParams.min_fix_travel_m`).

Both follow the thesis's order of work: calibrate first, the thesis's way
(:func:`~indoorloc.experiments.fusion_thesis.thesis_calibration`: epsilon from ten
protractor turns, the gyro bias from standing still), then localize. Our filters
(:data:`OURS`) get our calibration, which adds the odometry's distance scale from a
measured line (:func:`~indoorloc.experiments.fusion_thesis.full_calibration`); the
thesis's methods keep the thesis's. In experiment 2
the estimator that drives must be calibrated before the robot moves, so the run begins
with :data:`PRE_STANDSTILL_S` at rest for the gyro's bias (thesis Sec. 4.3); the
methods scored afterwards read the calibration of the whole log, as in experiment 1.

Scoring (thesis Eq. 27): ``100 |true - mean estimate| / distance travelled``, the
distance being the true path's length. :func:`aggregate` reads it two ways
(:data:`READINGS`):

``"end"``, the thesis's reading
    Eq. 27 divides by the *total* distance travelled, and Table 3 gives Northstar
    "within 2 m" and "at 3 m": each run is scored once, where it ends. Experiment 1 has
    three runs per session (the lines): a method's min, mean and max are over them;
    Northstar "within 2 m" is each line read at its 2 m mark, "at 3 m" at its end.
    Experiment 2 has one run per seed: its min and max are over seeds.
``"stops"``, ours, stricter
    Every stop after :data:`MIN_TRAVEL_M` of travel, each divided by the travel up to
    it; per seed a method gets the min, mean and max over its stops (experiment 1: over
    the three lines pooled).

Either way a method's mean over seeds comes with a 95 % Student-t interval.

Trials run through :func:`~indoorloc.experiments.montecarlo.run_trials` (any executor,
cached); :func:`table3` is ``indoorloc run table3 --seeds N --json``.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import replace

import numpy as np
import pandas as pd
from scipy import stats

from ..evaluation import json_safe
from . import register
from .fusion_thesis import THESIS_METHODS, calibrated, full_calibration, thesis_calibration
from .montecarlo import run_trials, trial_seeds

__all__ = [
    "ANIMATED",
    "DRIVER",
    "EXP1_LINES",
    "METHODS",
    "MIN_TRAVEL_M",
    "OURS",
    "READINGS",
    "TABLE3_METHODS",
    "aggregate",
    "animate_experiment2",
    "animated_estimates",
    "calibrated_methods",
    "displacement",
    "drive_mission",
    "eq27_per_stop",
    "error_by_mark",
    "experiment1_trial",
    "experiment2_log",
    "experiment2_trial",
    "gyro_residual_study",
    "ranking_from",
    "repair_study",
    "score_log",
    "stop_statistics",
    "table3",
    "table3_configs",
    "table3_frame",
    "table3_trial",
    "targets",
]

METHODS = (*THESIS_METHODS, "ekf")
"""The thesis's methods of Table 3 (with the calibrated and switching variants) and our EKF."""
EXP1_LINES = {"y": "exp1-y", "x": "exp1-x", "diag": "exp1-diag"}
"""Experiment 1's three lines (thesis Fig. 33) and their scenarios."""
DRIVER = "method2"
"""The estimator the controller steers on in experiment 2: the thesis's best method."""
SAMPLES_PER_STOP = 20
"""Samples per stop and method (thesis Sec. 4.9.1: 20 data points, the N-point window)."""
SAMPLE_RATE_HZ = 10.0
"""Rate of those samples: Northstar's frame rate, so 20 samples span a 2 s stop."""
MIN_TRAVEL_M = 0.5
"""Travel before a stop counts for Eq. 27: below it the ratio divides by almost
nothing (Northstar's 6 cm near the origin is 60 % of a 10 cm step), and the thesis's
ranges (a few per cent) cannot include such stops."""
PRE_STANDSTILL_S = 10.0
"""Standstill before experiment 2's run: the gyro bias for the estimator that drives."""
EXP2_STEP_M = 0.25
EXP2_DWELL_S = 20.0
"""Experiment 2's 25 cm steps and 20 s stops (thesis Sec. 4.9.2)."""
THINNED = ("ekf_coloured_thinned",)
"""Scored on experiment 2 only: our repaired EKF, which applies one beacon fix per
:data:`~indoorloc.fusion.ekf.THINNED_FIX_PARAMS`'s ``min_fix_travel_m`` of wheel travel."""
OURS = ("ekf", *THINNED)
"""Our filters: scored on the log calibrated by
:func:`~indoorloc.experiments.fusion_thesis.full_calibration` (the thesis's calibration
and the distance scale); every other method reads the thesis's calibration."""
WITHIN_M = 2.0
"""Northstar's "optimum field of view" (thesis Sec. 4.9.3: 3-4 % within 2 m)."""
FAR_M = 2.9
"""Stops at least this far from the origin are Table 3's "at 3 m" (the lines' ends)."""


# ------------------------------------------------------------------ stops and samples
def stop_statistics(estimate: pd.DataFrame, stop_end_s, n: int = SAMPLES_PER_STOP) -> dict:
    """Mean and standard deviation of ``n`` samples of an estimate before each stop's end.

    Samples are taken at ``1 / SAMPLE_RATE_HZ`` spacing ending at ``stop_end_s``; each is
    the last estimate row at or before its time (what the robot believed then). Returns
    arrays ``mean`` (S, 3) and ``std`` (S, 3) (heading statistics on the circle).
    """
    t_est = estimate["t"].to_numpy(dtype=float)
    pose = estimate[["x", "y", "theta"]].to_numpy(dtype=float)
    ends = np.asarray(stop_end_s, dtype=float)
    times = ends[:, None] - np.arange(n)[None, ::-1] / SAMPLE_RATE_HZ  # (S, n)
    idx = np.clip(np.searchsorted(t_est, times + 1e-9, side="right") - 1, 0, None)
    s = pose[idx]  # (S, n, 3)
    heading = np.exp(1j * s[..., 2])
    mean_heading = np.angle(heading.mean(axis=1))
    dev = np.angle(heading * np.exp(-1j * mean_heading)[:, None])
    mean = np.column_stack([s[..., 0].mean(1), s[..., 1].mean(1), mean_heading])
    std = np.column_stack([s[..., 0].std(1), s[..., 1].std(1), dev.std(1)])
    return {"mean": mean, "std": std}


def _truth_at(truth: pd.DataFrame, t_s) -> tuple[np.ndarray, np.ndarray]:
    """True (x, y) and true distance travelled at the times ``t_s``."""
    tg = truth["t"].to_numpy(dtype=float)
    g = truth[["x", "y"]].to_numpy(dtype=float)
    path = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(g, axis=0).T))])
    t = np.asarray(t_s, dtype=float)
    xy = np.column_stack([np.interp(t, tg, g[:, 0]), np.interp(t, tg, g[:, 1])])
    return xy, np.interp(t, tg, path)


def score_log(log, stop_end_s, methods) -> dict:
    """Every method's per-stop statistics on a calibrated log, and the true stops.

    ``methods``: registered names, or a mapping of names to estimators (a filter with
    settings of its own). Returns a trial's shape: ``stops`` (end times, true x, y,
    distance travelled) and per method the 20-sample ``mean`` and ``std`` at each stop
    (:func:`stop_statistics`).
    """
    from ..fusion import localize
    from ..logs import Log

    true_xy, travelled = _truth_at(log.ground_truth, stop_end_s)
    # The replay keeps only the truth's first row (the surveyed home pose and start time
    # that localize reads): no method eats the 50 Hz truth, and skipping it halves the
    # messages a replay walks through.
    replay = Log(dict(log.meta), {**log.streams, "ground_truth": log.ground_truth.iloc[:1]})
    out = {
        "stops": {
            "t_s": [float(t) for t in stop_end_s],
            "true_xy_m": true_xy.tolist(),
            "travelled_m": travelled.tolist(),
        },
        "methods": {},
    }
    named = methods.items() if isinstance(methods, dict) else ((m, m) for m in methods)
    for m, method in named:
        with warnings.catch_warnings():
            # a thesis method may warn about its own choices (a fix it rejects); the
            # scores show their effect
            warnings.simplefilter("ignore", RuntimeWarning)
            est = localize(replay, method)
        st = stop_statistics(est, stop_end_s)
        out["methods"][m] = {"mean": st["mean"].tolist(), "std": st["std"].tolist()}
    return out


def calibrated_methods(log, seed: int, methods) -> dict:
    """``methods`` for :func:`score_log`: the thesis's by name (the log's calibration),
    :data:`OURS` built on the log with :func:`full_calibration` instead."""
    from ..fusion import make

    ours = [m for m in methods if m in OURS]
    full = calibrated(log, full_calibration(log, seed)) if ours else None
    return {m: make(m, full) if m in OURS else m for m in methods}


# ------------------------------------------------------------------ experiment 1
def experiment1_trial(
    seed: int, line: str, methods=METHODS, length_m: float = 3.0, engine: str = "kinematic"
) -> dict:
    """One seed of experiment 1 along one line: per stop, each method's mean and std.

    ``length_m`` below 3 keeps only the stops up to that distance (quick runs);
    ``engine="pybullet"`` drives the line over the lab's floor defects (slow).
    """
    from ..simulation.scenarios import EXP1_DWELL_S, get_scenario, run_scenario

    sc = get_scenario(EXP1_LINES[line])
    if length_m < 3.0:
        keep = round(length_m / 0.1)
        sc = replace(sc, waypoints=sc.waypoints[:keep])
    log = run_scenario(sc, seed=seed, engine=engine)
    log = calibrated(log, thesis_calibration(log, seed))
    ends = [t + EXP1_DWELL_S for t in log.meta["source"]["arrivals_t_s"]]
    return {"line": line, **score_log(log, ends, calibrated_methods(log, seed, methods))}


# ------------------------------------------------------------------ experiment 2
def drive_mission(simulator, estimator, mission, t_max_s: float | None = None) -> dict:
    """:func:`indoorloc.navigation.run_mission`'s closed loop, each dwell in one step.

    The same loop (the controller reads the estimate once per control period; the
    estimator eats every sensor message but the truth), except that once the robot is
    at rest for a dwell, the simulator advances the whole dwell at once and the
    estimator then eats its messages. The commands are zero throughout a dwell
    whatever the estimate, so the run is the same; the simulator's per-call overhead
    (Northstar frames one at a time) no longer dominates 20 s stops.

    Returns the runner's arrivals (:class:`~indoorloc.navigation.mission.Arrival`),
    whether the mission finished, and the stop ends (s) of waypoints with a dwell.
    """
    from ..navigation.mission import MissionRunner

    robot = simulator.robot_nominal
    dt_s = 1.0 / simulator.control_rate_hz
    half_track = robot.wheelbase_m / 2.0
    runner = MissionRunner(mission, robot)
    estimator.start(simulator.t_s, np.asarray(simulator.start_pose, dtype=float))
    if t_max_s is None:
        # generous: three times the cruise time, every dwell, a slow half turn per point
        v = mission.params.cruise_speed_m_s or robot.max_speed_m_s
        dwell = sum(w.dwell_s for w in mission.waypoints)
        t_max_s = 3.0 * mission.path_length_m / v + dwell + 18.0 * len(mission.waypoints)
    t_end = simulator.t_s + t_max_s
    while simulator.t_s < t_end:
        for msg in simulator.new_messages():
            if msg.stream not in ("ground_truth", "sonar"):
                estimator.process(msg)
        v, w = runner.command(simulator.t_s, estimator.pose, dt_s)
        if runner.finished:
            break
        if runner.phase == "dwell" and v == 0.0 == w:
            last = runner.arrivals[-1]
            until = last.t_rest_s + mission.waypoints[last.index].dwell_s
            simulator.step(0.0, 0.0, n_periods=max(1, round((until - simulator.t_s) / dt_s)))
        else:
            simulator.step(v - w * half_track, v + w * half_track)
    stop_ends = [
        a.t_rest_s + mission.waypoints[a.index].dwell_s
        for a in runner.arrivals
        if mission.waypoints[a.index].dwell_s > 0
    ]
    return {"arrivals": runner.arrivals, "finished": runner.finished, "stop_end_s": stop_ends}


def experiment2_log(
    seed: int,
    driver: str = DRIVER,
    corners=None,
    dwell_s: float = EXP2_DWELL_S,
    engine: str = "kinematic",
):
    """Experiment 2 driven by the controller on ``driver``'s pose; the calibrated log.

    Returns ``(log, drive)``: the log calibrated the thesis's way over the whole run,
    and :func:`drive_mission`'s result (its stop ends are also in the log's
    ``[source] stop_end_s``).
    """
    from .. import fusion
    from ..navigation.mission import Mission
    from ..simulation import make_simulator
    from ..simulation.scenarios import EXP2_CORNERS, LAB_ROBOT_TRUE
    from .navigation import ESTIMATOR_PARAMS

    mission = Mission.along(
        corners if corners is not None else EXP2_CORNERS,
        step_m=EXP2_STEP_M,
        dwell_s=dwell_s,
        params=ESTIMATOR_PARAMS,
    )
    sim = make_simulator(
        engine,
        robot_true=LAB_ROBOT_TRUE,
        seed=seed,
        start_pose=(0.0, 0.0, math.pi / 2),  # the thesis's home pose, facing +y
    )
    try:
        sim.step(0.0, 0.0, n_periods=round(PRE_STANDSTILL_S * sim.control_rate_hz))
        before = sim.to_log()
        sim.new_messages()  # the standstill is calibration data, not the run
        est = fusion.make(driver, calibrated(before, thesis_calibration(before, seed)))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # as in score_log
            drive = drive_mission(sim, est, mission)
        log = sim.to_log(
            {
                "scenario": "exp2-controller",
                "driver": driver,
                "stop_end_s": [float(t) for t in drive["stop_end_s"]],
            }
        )
    finally:
        sim.close()
    return calibrated(log, thesis_calibration(log, seed)), drive


def experiment2_trial(
    seed: int,
    methods=METHODS,
    driver: str = DRIVER,
    quick: bool = False,
    engine: str = "kinematic",
    thinned=(),
) -> dict:
    """One seed of experiment 2: per stop, each method's mean and std (20 samples).

    ``thinned`` methods are scored as well (experiment 2's extra rows, :data:`THINNED`).
    ``quick``: the path's first two legs with 2 s stops (tests).
    """
    from ..simulation.scenarios import EXP2_CORNERS

    corners = EXP2_CORNERS[:3] if quick else EXP2_CORNERS
    dwell = 2.0 if quick else EXP2_DWELL_S
    log, drive = experiment2_log(seed, driver, corners, dwell, engine)
    out = score_log(log, drive["stop_end_s"], calibrated_methods(log, seed, [*methods, *thinned]))
    out["finished"] = bool(drive["finished"])
    out["duration_s"] = float(log.ground_truth["t"].iloc[-1])
    return out


def table3_trial(experiment: str, seed: int, **kwargs) -> dict:
    """One trial of either experiment (one function, so one process pool serves both)."""
    if experiment == "experiment1":
        return experiment1_trial(seed, **kwargs)
    if experiment == "experiment2":
        return experiment2_trial(seed, **kwargs)
    raise ValueError(f"experiment must be 'experiment1' or 'experiment2', not {experiment!r}")


def table3_configs(
    seed: int = 0, seeds: int = 8, quick: bool = False, methods=METHODS, thinned=THINNED
):
    """Trial configurations: experiment 2's (the long ones) first, then experiment 1's.

    One seed is one session in the lab: the same Northstar installation and robot for
    the three lines of experiment 1 and for experiment 2.
    """
    ss = trial_seeds(seed, seeds)
    m = list(methods)
    exp2 = [
        {
            "experiment": "experiment2",
            "seed": s,
            "methods": m,
            "quick": quick,
            "thinned": list(thinned),
        }
        for s in ss
    ]
    length = {"length_m": 1.0} if quick else {}
    exp1 = [
        {"experiment": "experiment1", "seed": s, "line": line, "methods": m, **length}
        for s in ss
        for line in EXP1_LINES
    ]
    return exp2 + exp1


def repair_study(log, stop_end_s, seed: int, methods=("ekf", "ekf_coloured")) -> pd.DataFrame:
    """Mean Eq. 27 error (%) of EKFs on ``log`` applying every fix and fewer fixes.

    The filters are ours, so they read :func:`full_calibration` (with ``seed``, the
    trial's).

    Separates the two parts of the repair for a filter that treats Northstar's bias as
    white noise: a model of the bias (``ekf_coloured``) and fewer copies of it (each
    filter again with :data:`~indoorloc.fusion.ekf.THINNED_FIX_PARAMS`'s
    ``min_fix_travel_m``). Columns "all fixes" and "one per <step> cm of travel".
    """
    from ..fusion import make
    from ..fusion.ekf import THINNED_FIX_PARAMS

    log = calibrated(log, full_calibration(log, seed))
    step_m = THINNED_FIX_PARAMS.min_fix_travel_m
    spaced = {m: make(m, log, params=THINNED_FIX_PARAMS) for m in methods}
    cols = {"all fixes": list(methods), f"one per {100 * step_m:g} cm of travel": spaced}
    out = {}
    for col, ms in cols.items():
        trial = score_log(log, stop_end_s, ms)
        out[col] = {m: _per_seed([trial], m)["mean"] for m in methods}
    return pd.DataFrame(out)


def gyro_residual_study(
    logs, stop_ends, residuals_rad_s, methods=("gyrodometry", "method2"), reading: str = "end"
) -> pd.DataFrame:
    """Mean Eq. 27 error (%) of gyro-aided methods when the bias subtracted is off.

    The thesis subtracted one constant, 0.3 deg/s, measured once (Sec. 4.3); what it
    left of each session's bias is not reported. Each log (calibrated, with its stop
    ends) is replayed with ``residual`` added to its calibration's gyro bias, so the
    methods integrate that much residual rate. Returns the mean over logs of Eq. 27 in
    ``reading`` (:data:`READINGS`), one row per residual (deg/s, the index) and one
    column per method.
    """
    from ..fusion.odometry import Calibration

    score = _scorer(reading)
    rows = {}
    for res in residuals_rad_s:
        per = {m: [] for m in methods}
        for log, ends in zip(logs, stop_ends, strict=True):
            cal = Calibration.from_meta(log.meta)
            off = calibrated(log, replace(cal, gyro_bias_rad_s=cal.gyro_bias_rad_s + res))
            trial = score_log(off, ends, methods)
            for m in methods:
                per[m].append(score([trial], m)["mean"])
        rows[math.degrees(res)] = {m: float(np.mean(v)) for m, v in per.items()}
    out = pd.DataFrame.from_dict(rows, orient="index")
    out.index.name = "residual bias (deg/s)"
    return out


# ------------------------------------------------------------------ scoring
def eq27_per_stop(trial: dict, method: str) -> pd.DataFrame:
    """Thesis Eq. 27 at every stop of a trial (all stops, before :data:`MIN_TRAVEL_M`).

    Columns: true x, y (m), distance travelled (m), distance from the origin (m),
    position error of the 20-sample mean (m) and the error % of distance.
    """
    true_xy = np.asarray(trial["stops"]["true_xy_m"], dtype=float)
    travelled = np.asarray(trial["stops"]["travelled_m"], dtype=float)
    mean = np.asarray(trial["methods"][method]["mean"], dtype=float)
    err = np.hypot(*(mean[:, :2] - true_xy).T)
    with np.errstate(divide="ignore", invalid="ignore"):
        pct = np.where(travelled > 0, 100.0 * err / travelled, np.nan)
    return pd.DataFrame(
        {
            "x_m": true_xy[:, 0],
            "y_m": true_xy[:, 1],
            "travelled_m": travelled,
            "from_origin_m": np.hypot(*true_xy.T),
            "error_m": err,
            "error_pct": pct,
        }
    )


def error_by_mark(trials: list[dict], method: str) -> pd.DataFrame:
    """Median over trials of a method's position error at each mark of experiment 1.

    Trials of the same line share their marks (stop k of every seed is the same ruled
    mark); returns one row per (line, stop): the mark's mean distance from the origin
    (m) and the median error (m), sorted by distance.
    """
    per = pd.concat(
        [
            eq27_per_stop(r, method).assign(line=r["line"], stop=np.arange(len(r["stops"]["t_s"])))
            for r in trials
        ]
    )
    g = per.groupby(["line", "stop"])
    out = pd.DataFrame(
        {"from_origin_m": g["from_origin_m"].mean(), "error_m": g["error_m"].median()}
    )
    return out.sort_values("from_origin_m").reset_index()


def _per_seed(
    trials: list[dict], method: str, where=None, min_travel_m: float = MIN_TRAVEL_M
) -> dict | None:
    """min, mean, max of Eq. 27 over one seed's stops (its trials pooled)."""
    frame = pd.concat([eq27_per_stop(t, method) for t in trials], ignore_index=True)
    keep = frame["travelled_m"] >= min_travel_m
    if where is not None:
        keep &= where(frame)
    pct = frame.loc[keep, "error_pct"].to_numpy()
    if not pct.size:
        return None
    return {"min": float(pct.min()), "mean": float(pct.mean()), "max": float(pct.max())}


def _run_end(
    trial: dict, method: str, within_m: float | None = None, reach_m: float | None = None
) -> float | None:
    """Eq. 27 read once per run, at its last stop; with ``within_m``, at its last stop
    within that travel (a line's 2 m mark); with ``reach_m``, only if the run got that
    far (None otherwise: a run cut short)."""
    f = eq27_per_stop(trial, method)
    if within_m is not None:
        f = f[f["travelled_m"] <= within_m + 0.05]
    if not len(f) or (reach_m is not None and f["travelled_m"].iloc[-1] < reach_m):
        return None
    return float(f["error_pct"].iloc[-1])


def _per_seed_end(trials: list[dict], method: str, **where) -> dict | None:
    """min, mean, max of Eq. 27 over one seed's runs, each read at its end (:func:`_run_end`)."""
    v = [e for t in trials if (e := _run_end(t, method, **where)) is not None]
    if not v:
        return None
    return {"min": float(min(v)), "mean": float(np.mean(v)), "max": float(max(v))}


def _over_seeds(per_seed: list[dict], range_over_seeds: bool = False) -> dict:
    """Averages over seeds and a 95 % Student-t interval for the mean (NaN for one seed).

    ``range_over_seeds``: min and max are the extremes of the seeds' means (one run per
    seed) instead of the mean over seeds of each seed's min and max.
    """
    means = np.array([p["mean"] for p in per_seed])
    n = means.size
    centre = float(means.mean())
    if n > 1:
        half = float(stats.t.ppf(0.975, n - 1) * means.std(ddof=1) / math.sqrt(n))
    else:
        half = math.nan
    if range_over_seeds:
        lo, hi = float(means.min()), float(means.max())
    else:
        lo = float(np.mean([p["min"] for p in per_seed]))
        hi = float(np.mean([p["max"] for p in per_seed]))
    return {
        "min": lo,
        "max": hi,
        "mean": centre,
        "ci95": [centre - half, centre + half],
    }


def _is_within(frame):
    return frame["from_origin_m"] <= WITHIN_M


def _is_far(frame):
    return frame["from_origin_m"] >= FAR_M


READINGS = ("end", "stops")
"""The two readings of Eq. 27 (module docstring): the thesis's, each run at its end,
and ours, every stop."""


def _scorer(reading: str):
    """A seed's min, mean and max of Eq. 27 in ``reading``: :func:`_per_seed_end` or
    :func:`_per_seed` (same call: trials, method, and the reading's own filters)."""
    if reading not in READINGS:
        raise ValueError(f"reading must be one of {READINGS}, not {reading!r}")
    return _per_seed_end if reading == "end" else _per_seed


def _by_seed(results: list[dict], configs: list[dict], experiment: str) -> list[list[dict]]:
    """One experiment's trial results grouped by seed (a seed's lines together), in the
    configurations' order."""
    groups: dict[int, list[dict]] = {}
    for cfg, res in zip(configs, results, strict=True):
        if cfg["experiment"] == experiment:
            groups.setdefault(cfg["seed"], []).append(res)
    return list(groups.values())


def aggregate(results: list[dict], configs: list[dict], reading: str = "end") -> dict:
    """Table 3 from trial results: per experiment and method, Eq. 27's min, max, mean, ci95.

    ``reading`` is one of :data:`READINGS`. ``mean`` is the mean over seeds of each
    seed's mean error %, with ``ci95`` its 95 % t interval over seeds; ``min`` / ``max``
    the thesis's "Min to Max" (module docstring). Experiment 1 also gets Northstar
    within 2 m of the origin and at 3 m (Table 3's two Northstar entries) as
    ``northstar_within_2m`` and ``northstar_at_3m``.
    """
    score = _scorer(reading)
    if reading == "end":
        near, far = {"within_m": WITHIN_M}, {"reach_m": FAR_M}
    else:
        near, far = {"where": _is_within}, {"where": _is_far}
    out: dict[str, dict] = {}
    for exp in ("experiment1", "experiment2"):
        groups = _by_seed(results, configs, exp)
        if not groups:
            continue
        methods = list(groups[0][0]["methods"])
        spread = reading == "end" and exp == "experiment2"
        table = {}
        for m in methods:
            per = [p for g in groups if (p := score(g, m))]
            if per:
                table[m] = {"error_pct": _over_seeds(per, spread)}
        if exp == "experiment1" and "northstar" in methods:
            for key, kw in (("northstar_within_2m", near), ("northstar_at_3m", far)):
                per = [p for g in groups if (p := score(g, "northstar", **kw))]
                if per:
                    table[key] = {"error_pct": _over_seeds(per)}
        out[exp] = table
    return json_safe(out)


TABLE3_METHODS = ("odometry", "gyrodometry", "northstar", "method1", "method2")
"""The five methods of the thesis's Table 3, whose ranking the thesis claims."""


def ranking_from(
    results: list[dict], configs: list[dict], experiment: str, min_travel_m_values
) -> pd.DataFrame:
    """Mean Eq. 27 error (%) of Table 3's five methods, counting stops from each distance.

    The thesis does not say from which stop its percentages count; near the start the
    ratio divides by almost nothing, so the choice weighs most on the methods whose
    error does not grow with the distance (Northstar, methods 1 and 2). One row per
    first counted distance (m), one column per method (experiment 1's Northstar within
    :data:`WITHIN_M`, as in Table 3); each entry the mean over seeds of each seed's mean.
    """
    groups = _by_seed(results, configs, experiment)
    where = _is_within if experiment == "experiment1" else None
    rows = {}
    for d in min_travel_m_values:
        row = {}
        for m in TABLE3_METHODS:
            w = where if m == "northstar" else None
            per = [p for g in groups if (p := _per_seed(g, m, w, d))]
            row[m] = float(np.mean([p["mean"] for p in per])) if per else math.nan
        rows[float(d)] = row
    out = pd.DataFrame.from_dict(rows, orient="index")
    out.index.name = "first counted stop (m travelled)"
    return out


def displacement(trial: dict, method: str) -> dict:
    """Measured against true displacement along an experiment-1 line (thesis Fig. 35-40).

    The y line compares y, the x line x, the 45 deg line the hypotenuse sqrt(x^2 + y^2)
    (the thesis's Pythagoras). Returns arrays ``true_m``, ``measured_m`` (the 20-sample
    mean) and ``std_m`` (the samples' spread of that coordinate; for the hypotenuse,
    propagated to first order from x and y, as independent).
    """
    true_xy = np.asarray(trial["stops"]["true_xy_m"], dtype=float)
    mean = np.asarray(trial["methods"][method]["mean"], dtype=float)
    std = np.asarray(trial["methods"][method]["std"], dtype=float)
    line = trial["line"]
    if line in ("x", "y"):
        k = 0 if line == "x" else 1
        return {"true_m": true_xy[:, k], "measured_m": mean[:, k], "std_m": std[:, k]}
    r = np.hypot(mean[:, 0], mean[:, 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        sd = np.hypot(mean[:, 0] * std[:, 0], mean[:, 1] * std[:, 1]) / r
    return {"true_m": np.hypot(*true_xy.T), "measured_m": r, "std_m": np.nan_to_num(sd)}


def table3_frame(table: dict) -> pd.DataFrame:
    """Table 3, ours beside the thesis's: one row per method, both experiments.

    Ours: "min - max" (means over seeds) and the mean with its 95 % interval, in %.
    """
    from .fusion_thesis import THESIS_TABLE3_PCT

    thesis_keys = {"northstar_within_2m": "northstar"}
    rows = {}
    for exp, label in (("experiment1", "exp. 1"), ("experiment2", "exp. 2")):
        for m, v in table.get(exp, {}).items():
            e = v["error_pct"]
            th = THESIS_TABLE3_PCT[exp].get(thesis_keys.get(m, m))
            if exp == "experiment1" and m == "northstar":
                th = None  # the thesis gives Northstar within 2 m and at 3 m only
            if m == "northstar_at_3m":
                th = (10.0, 10.0)
            lo, hi = e["ci95"]
            row = rows.setdefault(m, {})
            if th is None:
                row[(label, "thesis")] = ""
            else:
                row[(label, "thesis")] = (
                    f"{th[0]:g}" if th[0] == th[1] else f"{th[0]:g} - {th[1]:g}"
                )
            row[(label, "ours: min - max")] = f"{e['min']:.1f} - {e['max']:.1f}"
            ci = "" if lo is None else f" [{lo:.2f}, {hi:.2f}]"
            row[(label, "ours: mean [95 % CI]")] = f"{e['mean']:.2f}{ci}"
    frame = pd.DataFrame.from_dict(rows, orient="index")
    frame.columns = pd.MultiIndex.from_tuples(frame.columns)
    return frame.fillna("")


def targets(table: dict) -> dict:
    """The issue's targets, measured: each a boolean with the numbers it compares.

    The thesis's ranking, from the mean error % of each run: odometry is the worst of
    the thesis's Table 3 methods and method 2 the best (and better than method 1, the
    thesis's headline), in both experiments; Northstar
    within 2 m beats Northstar at 3 m (experiment 1). Ours: each of :data:`OURS` in
    the table (the plain EKF and the consistent one), its mean on experiment 2 <= 1 %
    and at most half of method 2's.
    """
    table_methods = TABLE3_METHODS
    out = {}
    for exp in ("experiment1", "experiment2"):
        mean = {m: table[exp][m]["error_pct"]["mean"] for m in table_methods}
        if exp == "experiment1":
            mean["northstar"] = table[exp]["northstar_within_2m"]["error_pct"]["mean"]
        out[f"{exp}: odometry worst"] = (max(mean, key=mean.get) == "odometry", mean)
        out[f"{exp}: method 2 best"] = (min(mean, key=mean.get) == "method2", mean)
        out[f"{exp}: method 2 beats method 1"] = (
            mean["method2"] < mean["method1"],
            (mean["method2"], mean["method1"]),
        )
    if "northstar_at_3m" in table["experiment1"]:  # absent from runs shorter than 3 m
        near = table["experiment1"]["northstar_within_2m"]["error_pct"]["mean"]
        far = table["experiment1"]["northstar_at_3m"]["error_pct"]["mean"]
        out["experiment1: northstar good within 2 m, poor at 3 m"] = (near < far, (near, far))
    m2 = table["experiment2"]["method2"]["error_pct"]["mean"]
    for m in (m for m in OURS if m in table["experiment2"]):
        ours = table["experiment2"][m]["error_pct"]["mean"]
        out[f"experiment2: {m} <= 1 %"] = (ours <= 1.0, ours)
        out[f"experiment2: {m} <= method 2 / 2"] = (ours <= m2 / 2.0, (ours, m2))
    return out


@register("table3", "the thesis's experiments 1 and 2 over seeds: Table 3 with 95 % CIs")
def table3(seed: int = 0, seeds: int = 1, quick: bool = False) -> dict:
    """``{"experiment1": {method: {"error_pct": {min, max, mean, ci95}}}, "experiment2": ...}``.

    Eq. 27 as the thesis reads it (each run at its end); :func:`aggregate` with
    ``reading="stops"`` gives ours.
    """
    configs = table3_configs(seed, seeds, quick)
    results = run_trials(table3_trial, configs, desc="table3")
    return aggregate(results, configs)


# ------------------------------------------------------------------ the moving figure
ANIMATED = ("odometry", "gyrodometry", "method1", "method2", "ekf")
"""Estimators the animation follows (the thesis's path of improvement, then ours)."""
ELLIPSE_CHI2_2DOF_95 = 5.991
"""95 % quantile of chi-square with 2 degrees of freedom: the ellipse's squared radius."""


def animated_estimates(log, methods=ANIMATED) -> dict:
    """Each animated method's estimate over ``log`` (what :func:`animate_experiment2` draws)."""
    from ..fusion import localize

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # as in score_log
        return {m: localize(log, m) for m in methods}


def frame_times(truth: pd.DataFrame, n_frames: int, still_weight_m_per_s: float = 0.005):
    """``n_frames`` times spread evenly over travel, so 20 s stops do not fill the film.

    The clock is true distance travelled plus ``still_weight_m_per_s`` times the elapsed
    time: a stop still gets a frame or so, a 25 cm leg several.
    """
    t = truth["t"].to_numpy(dtype=float)
    g = truth[["x", "y"]].to_numpy(dtype=float)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(g, axis=0).T))])
    s = s + still_weight_m_per_s * (t - t[0])
    return np.interp(np.linspace(0.0, s[-1], n_frames), s, t)


def animate_experiment2(log, estimates: dict, n_frames: int = 120, dpi: int = 80):
    """Top view of experiment 2: the true robot, each estimator's pose and 95 % ellipse.

    ``estimates`` maps method names to :func:`indoorloc.fusion.localize` frames. Returns
    a :class:`matplotlib.animation.FuncAnimation` (render with ``to_jshtml()``).
    """
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation
    from matplotlib.patches import Ellipse

    from ..plots.simulated_lab import lab_top_view

    truth = log.ground_truth
    times = frame_times(truth, n_frames)
    fig, ax = plt.subplots(figsize=(5.2, 5.2), dpi=dpi)
    lab_top_view(ax, scenarios=())
    ax.set(xlim=(-0.5, 3.5), ylim=(-0.5, 3.5), xlabel="x (m)", ylabel="y (m)")
    tt = truth["t"].to_numpy(dtype=float)
    txy = truth[["x", "y", "theta"]].to_numpy(dtype=float)
    (trail,) = ax.plot([], [], color="k", lw=1.2, label="true path")
    (robot,) = ax.plot([], [], "ko", ms=7)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    artists = []
    for i, (name, est) in enumerate(estimates.items()):
        c = colours[(i + 1) % len(colours)]
        (dot,) = ax.plot([], [], "o", color=c, ms=5, label=name)
        (nose,) = ax.plot([], [], "-", color=c, lw=1.5)
        ell = Ellipse((0, 0), 0, 0, fill=False, color=c, lw=1.2, visible=False)
        ax.add_patch(ell)
        e_t = est["t"].to_numpy(dtype=float)
        artists.append((est, e_t, dot, nose, ell))
    label = ax.text(0.02, 0.97, "", transform=ax.transAxes, va="top", fontsize=8)
    dots = [a[2] for a in artists]
    ax.legend(handles=[trail, *dots], loc="upper right", fontsize=9, framealpha=0.8)
    fig.tight_layout()

    def draw(k):
        t = times[k]
        j = int(np.searchsorted(tt, t, side="right"))
        trail.set_data(txy[:j, 0], txy[:j, 1])
        robot.set_data([txy[j - 1, 0]], [txy[j - 1, 1]])
        for est, e_t, dot, nose, ell in artists:
            r = est.iloc[max(0, int(np.searchsorted(e_t, t, side="right")) - 1)]
            dot.set_data([r.x], [r.y])
            nose.set_data(
                [r.x, r.x + 0.15 * math.cos(r.theta)], [r.y, r.y + 0.15 * math.sin(r.theta)]
            )
            cov = np.array([[r.cov_xx, r.cov_xy], [r.cov_xy, r.cov_yy]])
            if np.isfinite(cov).all():
                val, vec = np.linalg.eigh(cov)
                h, w = 2.0 * np.sqrt(ELLIPSE_CHI2_2DOF_95 * np.clip(val, 0.0, None))
                ell.set(center=(r.x, r.y), width=w, height=h, visible=True,
                        angle=math.degrees(math.atan2(vec[1, 1], vec[0, 1])))  # fmt: skip
        label.set_text(f"t = {t:5.0f} s")
        return []

    anim = FuncAnimation(fig, draw, frames=len(times), interval=100, blit=False)
    plt.close(fig)
    return anim
