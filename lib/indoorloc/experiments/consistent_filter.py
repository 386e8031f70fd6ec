"""Chapter "A consistent filter, and the kidnapped robot": data and experiments.

:func:`matched_log` draws a log from exactly the noise model :class:`~indoorloc.fusion.ekf.EKF`
assumes (wheel travel noise per metre, gyro white noise and a constant bias, beacon
noise growing with distance from the projector, range-bearing landmarks). On such data
a correct filter must be *consistent*: its NEES averages the state dimension and stays
inside the chi-square band (Bar-Shalom et al. 2001, Sec. 5.4). Options add what the
real Northstar does (heading-sign flips past 1.5 m, thesis Sec. 4.7.2), spurious fixes,
beacon outages and a kidnapping.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import pandas as pd

from ..fusion.ekf import EKFParams
from ..logs import Log
from ..robot import PIONEER_3DX
from . import register

__all__ = [
    "HELD_OUT_VARIANTS",
    "HELD_OUT_WORLD",
    "POSTS",
    "STOPS",
    "MatchedConfig",
    "held_out_log",
    "kidnap_study",
    "lab_comparison",
    "matched_log",
    "nees_study",
    "scale_study",
]


@dataclass(frozen=True)
class MatchedConfig:
    """What :func:`matched_log` draws; every noise level comes from an :class:`EKFParams`."""

    duration_s: float = 120.0
    dt_s: float = 0.02
    """Wheel and gyro period (50 Hz, the rate ARIA reports the P3-DX's encoders at)."""
    beacon_period_s: float = 0.1
    """Northstar's 10 Hz output."""
    landmark_period_s: float = 0.0
    """0: no landmark stream."""
    speed_m_s: float = 0.2
    stop_every_s: float = 0.0
    """Stand still for ``stop_s`` after every ``stop_every_s`` of driving (0: never)."""
    stop_s: float = 5.0
    gyro_bias_rad_s: float = math.radians(0.3)
    """The thesis's measured bias (Sec. 4.3)."""
    beacon_mount: tuple[float, float, float] = (-0.1, 0.0, 0.0)
    landmark_mount: tuple[float, float, float] = (0.15, 0.0, 0.0)
    flip_prob: float = 0.0
    """Chance a fix beyond ``flip_from_m`` reports its heading reflected (Sec. 4.7.2)."""
    flip_from_m: float = 1.5
    spurious_frac: float = 0.0
    """Fraction of fixes replaced by a uniform draw over the floor."""
    outage_s: tuple[float, float] | None = None
    """No beacon fixes in this time window (a person under the projector)."""
    kidnap_at_s: float | None = None
    """Teleport the robot here (it is carried away: the encoders see nothing)."""
    kidnap_to: tuple[float, float, float] = (1.2, -0.3, math.pi)
    """Inside Northstar's good field (1.24 m from the origin), 1-2 m from the wander."""
    floor_min_m: tuple[float, float] = (-0.5, -0.5)
    floor_max_m: tuple[float, float] = (3.5, 3.5)
    beacon_latency_s: float = 0.0
    """A fix is stamped this long after the pose it describes (Northstar: up to 100 ms);
    written to ``[sensors.northstar.params] latency_s``."""
    write_variances: bool = False
    """Write the fixes' var_x/var_y/var_theta columns (a sensor that reports its noise)."""
    landmark_xy: tuple[tuple[float, float], ...] | None = None
    """The landmarks' map (None: six reflectors on the walls of the 4 m x 4 m floor)."""
    landmark_half_fov_rad: float = math.radians(60.0)
    """A landmark is seen within this of the sensor's axis (a forward-looking sensor)."""
    landmark_max_range_m: float = 3.0


def _landmarks(xy=None) -> pd.DataFrame:
    # Reflectors on the four walls of the thesis's 4 m x 4 m floor.
    xy = xy or [(-0.5, 0.5), (-0.5, 2.5), (3.5, 0.5), (3.5, 2.5), (0.5, -0.5), (2.5, 3.5)]
    return pd.DataFrame(
        {"landmark_id": range(len(xy)), "x": [p[0] for p in xy], "y": [p[1] for p in xy]}
    )


def matched_log(
    rng: np.random.Generator,
    config: MatchedConfig | None = None,
    params: EKFParams | None = None,
    start_pose=(0.0, 0.0, 0.0),
) -> Log:
    """A log drawn from the EKF's own process and measurement models.

    The robot wanders inside the floor (heading-rate commands that turn it back from the
    walls), with wheel speeds logged as ``v_left``/``v_right``. The true motion of each
    period is the logged one perturbed by the EKF's process noise; the gyro sample at
    the start of a period is the true rate plus bias plus white noise of the EKF's
    variance; the first pose is drawn from the EKF's initial covariance.
    """
    c = config or MatchedConfig()
    p = params or EKFParams()
    robot = PIONEER_3DX
    n = round(c.duration_s / c.dt_s)
    dt = c.dt_s
    t = np.arange(n + 1) * dt
    # commands: speed with stops; yaw rate a smooth random walk steered away from walls
    drive = np.ones(n)
    if c.stop_every_s > 0:
        cycle = c.stop_every_s + c.stop_s
        drive = ((t[:-1] % cycle) < c.stop_every_s).astype(float)
    pose = np.array(start_pose, dtype=float) + rng.normal(
        0.0, [p.initial_xy_std_m, p.initial_xy_std_m, p.initial_theta_std_rad]
    )
    truth = np.empty((n + 1, 3))
    truth[0] = pose
    v_log = np.empty(n)
    w_true = np.empty(n)
    lo, hi = np.array(c.floor_min_m) + 0.6, np.array(c.floor_max_m) - 0.6
    centre = 0.5 * (lo + hi)
    w_cmd = 0.0
    kidnap_k = None if c.kidnap_at_s is None else round(c.kidnap_at_s / dt)
    for k in range(n):
        x, y, th = truth[k]
        w_cmd += rng.normal(0.0, 0.05)
        w_cmd = float(np.clip(w_cmd, -0.6, 0.6))
        if not (lo[0] < x < hi[0] and lo[1] < y < hi[1]):
            to_c = math.atan2(centre[1] - y, centre[0] - x)
            w_cmd = float(np.clip(2.0 * math.remainder(to_c - th, 2 * math.pi), -0.8, 0.8))
        v = c.speed_m_s * drive[k]
        # no turn in the first period after a stop: its gyro sample is read at standstill
        w = w_cmd * drive[k] * (drive[k - 1] if k else 1.0)
        v_log[k], w_true[k] = v, w
        dP = v * dt
        n_a = rng.normal(0.0, math.sqrt(p.travel_var_m2_per_m * abs(dP)))
        n_l = rng.normal(0.0, math.sqrt(p.lateral_var_m2_per_m * abs(dP)))
        dth = w * dt
        m = th + 0.5 * dth
        nx = x + (dP + n_a) * math.cos(m) - n_l * math.sin(m)
        ny = y + (dP + n_a) * math.sin(m) + n_l * math.cos(m)
        truth[k + 1] = nx, ny, math.remainder(th + dth, 2 * math.pi)
        if kidnap_k is not None and k + 1 == kidnap_k:
            truth[k + 1] = c.kidnap_to
    # gyro sample at t_k covers (t_k, t_k+1]; the filter's heading error grows by
    # (q + k |rate|) dt
    moving = drive > 0
    rate_var = p.gyro_rate_var_rad2_s + p.gyro_scale_var_per_rad * np.abs(w_true)
    g_noise = rng.normal(0.0, 1.0, n) * np.sqrt(rate_var / dt)
    still_noise = rng.normal(0.0, p.gyro_sample_std_rad_s, n)
    gyro = w_true + c.gyro_bias_rad_s + np.where(moving, g_noise, still_noise)
    # wheel speeds at t_k+1 describe (t_k, t_k+1]; they carry the logged (not true) motion
    half = 0.5 * robot.wheelbase_m * w_true
    wheels = pd.DataFrame({"t": t[1:], "v_left": v_log - half, "v_right": v_log + half})
    streams = {
        "wheels": wheels,
        "gyro": pd.DataFrame({"t": t[:-1], "omega_z": gyro}),
        "ground_truth": pd.DataFrame(
            {"t": t, "x": truth[:, 0], "y": truth[:, 1], "theta": truth[:, 2]}
        ),
    }
    if c.beacon_period_s > 0:
        streams["beacon"] = _beacon(rng, c, p, t, truth)
    if c.landmark_period_s > 0:
        lms = _landmarks(c.landmark_xy)
        streams["landmarks"] = lms
        streams["landmark_obs"] = _landmark_obs(rng, c, p, t, truth, lms)
    meta = {
        "robot": robot.to_dict(),
        "sensors": {
            "northstar": {
                "mount": dict(zip(("x_m", "y_m", "theta_rad"), c.beacon_mount, strict=True)),
                "params": {"latency_s": c.beacon_latency_s},
            },
            "landmark_obs": {
                "mount": dict(zip(("x_m", "y_m", "theta_rad"), c.landmark_mount, strict=True))
            },
        },
        "source": {"name": "indoorloc matched_log (the EKF's own noise model)"},
    }
    return Log(meta, streams)


def _sensor_poses(truth: np.ndarray, mount) -> np.ndarray:
    mx, my, mt = mount
    c, s = np.cos(truth[:, 2]), np.sin(truth[:, 2])
    return np.column_stack(
        [truth[:, 0] + c * mx - s * my, truth[:, 1] + s * mx + c * my, truth[:, 2] + mt]
    )


def _beacon(rng, c: MatchedConfig, p: EKFParams, t, truth) -> pd.DataFrame:
    step = round(c.beacon_period_s / c.dt_s)
    idx = np.arange(step, len(t), step)
    if c.outage_s is not None:
        idx = idx[(t[idx] < c.outage_s[0]) | (t[idx] > c.outage_s[1])]
    s = _sensor_poses(truth[idx], c.beacon_mount)
    std = np.array([p.beacon.std(x, y) for x, y in s[:, :2]])
    z = s + rng.normal(size=s.shape) * std[:, [0, 0, 1]]
    d = np.hypot(s[:, 0] - p.beacon.origin_xy_m[0], s[:, 1] - p.beacon.origin_xy_m[1])
    flip = (d > c.flip_from_m) & (rng.random(len(idx)) < c.flip_prob)
    z[flip, 2] = 2.0 * p.flip_axis_rad - z[flip, 2]
    bad = rng.random(len(idx)) < c.spurious_frac
    lo, hi = np.array(c.floor_min_m), np.array(c.floor_max_m)
    z[bad, :2] = rng.uniform(lo, hi, (int(bad.sum()), 2))
    z[bad, 2] = rng.uniform(-math.pi, math.pi, int(bad.sum()))
    z[:, 2] = np.remainder(z[:, 2] + math.pi, 2 * math.pi) - math.pi
    t_fix = t[idx] + c.beacon_latency_s
    out = pd.DataFrame({"t": t_fix, "x": z[:, 0], "y": z[:, 1], "theta": z[:, 2]})
    if c.write_variances:
        out["var_x"] = out["var_y"] = std[:, 0] ** 2
        out["var_theta"] = std[:, 1] ** 2
    return out


def _landmark_obs(rng, c: MatchedConfig, p: EKFParams, t, truth, lms) -> pd.DataFrame:
    step = round(c.landmark_period_s / c.dt_s)
    idx = np.arange(step, len(t), step)
    s = _sensor_poses(truth[idx], c.landmark_mount)
    rows = []
    for k, (sx, sy, sth) in zip(idx, s, strict=True):
        for lid, lx, ly in lms.itertuples(index=False):
            r = math.hypot(lx - sx, ly - sy)
            b = math.remainder(math.atan2(ly - sy, lx - sx) - sth, 2 * math.pi)
            if r > c.landmark_max_range_m or abs(b) > c.landmark_half_fov_rad:
                continue
            sr = max(p.landmark_range_std_m, p.landmark_range_rel * r)
            rb = math.remainder(b + rng.normal(0.0, p.landmark_bearing_std_rad), 2 * math.pi)
            rows.append((t[k], lid, r + rng.normal(0.0, sr), rb))
    return pd.DataFrame(rows, columns=["t", "landmark_id", "range", "bearing"])


# --- experiments ---------------------------------------------------------------------
STOPS = MatchedConfig(duration_s=60.0, stop_every_s=10.0, stop_s=3.0)
"""The standard matched run: a minute of wandering with a 3 s stop every 10 s."""


HELD_OUT_WORLD = replace(
    EKFParams(),
    travel_var_m2_per_m=1.6e-3,
    lateral_var_m2_per_m=4e-4,
    landmark_range_std_m=0.03,
    landmark_range_rel=0.01,
    landmark_bearing_std_rad=math.radians(1.0),
)
"""The world of :func:`held_out_log`: wheels four times noisier than the EKF's default
assumes, a laser better than its default landmark sensor."""


POSTS = (
    *((x, y) for x in (-0.5, 3.5) for y in (-0.5, 0.5, 1.5, 2.5, 3.5)),
    *((x, y) for y in (-0.5, 3.5) for x in (0.5, 1.5, 2.5)),
)
"""Sixteen posts round the floor, a metre apart: a 180 deg laser sees 5 to 10 at once."""

HELD_OUT_VARIANTS = {
    "": "the base log: a laser 25 cm ahead of the axle, wheels 3 % long, no gyro",
    "many_sightings": "a 180 deg laser (5 m) seeing 5 to 10 of 16 posts in every scan",
    "shared_scan_error": "as many_sightings, and half of each bearing's error variance "
    "shared by every sighting of its scan (the scan's own yaw jitter); the stated std is "
    "each bearing's total",
    "noise_half": "the laser's noise stated at half its true value",
    "noise_double": "the laser's noise stated at twice its true value",
    "clock_80ms": "the laser's readings stamped 80 ms after they were taken",
    "commands": "commanded velocities instead of wheel speeds: 0.15 s ahead of the motion, "
    "speed 10 % and turn rate 15 % above it",
    "wheel_gap": "no wheel samples for 5 s while the robot stands still for 7 s",
    "mount_yaw": "the laser's mount stated 2 deg off its true yaw",
}
"""The unseen logs :func:`held_out_log` draws: what a new user plausibly brings."""

COMMAND_LEAD_S = 0.15
COMMAND_SCALES = (1.10, 1.15)
"""How the ``commands`` variant's velocities misstate the motion (speed, turn rate):
MRCLAM's lead the motion by 0.17 s and overstate it by 12 % and 23 %."""


def held_out_log(
    seed: int = 0,
    duration_s: float = 300.0,
    wheel_scale: float = 1.03,
    mount_x_m: float = 0.25,
    variant: str = "",
) -> Log:
    """A log unlike the book's samples, for checking a default on data it was not built on.

    Wheel speeds and range-bearing landmark sightings from a laser ``mount_x_m`` ahead of
    the axle (5 Hz), no gyro, no beacon; the wheels overstate the motion by
    ``wheel_scale`` and are noisier than the EKF's defaults (:data:`HELD_OUT_WORLD`);
    the laser's noise is stated in ``[sensors.landmark_obs.noise]`` as a user would,
    and nothing else is: no ``[calibration]``. ``variant`` (:data:`HELD_OUT_VARIANTS`)
    changes one thing a new user's log may differ by.
    """
    if variant not in HELD_OUT_VARIANTS:
        raise ValueError(f"held_out_log: no variant {variant!r}; known: {list(HELD_OUT_VARIANTS)}")
    true_yaw = math.radians(2.0) if variant == "mount_yaw" else 0.0
    cfg = replace(
        STOPS,
        duration_s=duration_s,
        beacon_period_s=0.0,
        landmark_period_s=0.2,
        landmark_mount=(mount_x_m, 0.0, true_yaw),
    )
    if variant in ("many_sightings", "shared_scan_error"):
        cfg = replace(
            cfg, landmark_xy=POSTS, landmark_half_fov_rad=math.pi / 2, landmark_max_range_m=5.0
        )
    if variant == "wheel_gap":
        cfg = replace(cfg, stop_s=7.0)  # stops at 10-17 s, 27-34 s, 44-51 s, ...
    log = matched_log(np.random.default_rng(seed), cfg, HELD_OUT_WORLD)
    w = HELD_OUT_WORLD
    stated = {
        "half": 0.5, "double": 2.0
    }.get(variant.removeprefix("noise_"), 1.0)  # fmt: skip
    meta = {
        "robot": log.meta["robot"],
        "sensors": {
            "landmark_obs": {
                "mount": {"x_m": mount_x_m, "y_m": 0.0, "theta_rad": 0.0},
                "noise": {
                    "range_std_m": stated * w.landmark_range_std_m,
                    "range_rel_std": stated * w.landmark_range_rel,
                    "bearing_std_rad": stated * w.landmark_bearing_std_rad,
                },
            }
        },
        "source": {"name": "indoorloc held_out_log (a laser ahead of the axle, no gyro)"},
    }
    streams = {k: v for k, v in log.streams.items() if k != "gyro"}
    wheels = log.wheels.copy()
    if variant == "commands":
        wb = log.robot.wheelbase_m
        del streams["wheels"]
        streams["odometry"] = pd.DataFrame({
            "t": wheels["t"] - COMMAND_LEAD_S,
            "v": COMMAND_SCALES[0] * 0.5 * (wheels["v_left"] + wheels["v_right"]),
            "omega": COMMAND_SCALES[1] * (wheels["v_right"] - wheels["v_left"]) / wb,
        }).query("t > 0").reset_index(drop=True)  # fmt: skip
        meta["source"]["odometry_is_commands"] = True
        return Log(meta, streams)
    wheels[["v_left", "v_right"]] *= wheel_scale
    if variant == "wheel_gap":
        t = wheels["t"]
        wheels = wheels[(t <= 45.0) | (t >= 50.0)].reset_index(drop=True)
    if variant == "shared_scan_error":  # re-draw each bearing's error: half own, half the scan's
        obs = streams["landmark_obs"].copy()
        rng = np.random.default_rng([seed, 1])
        scans, scan = np.unique(obs["t"], return_inverse=True)
        sd = w.landmark_bearing_std_rad / math.sqrt(2.0)
        err = rng.normal(0.0, sd, len(obs)) + rng.normal(0.0, sd, len(scans))[scan]
        truth = _true_bearings(log, obs, cfg.landmark_mount)
        obs["bearing"] = np.remainder(truth + err + math.pi, 2 * math.pi) - math.pi
        streams["landmark_obs"] = obs
    if variant == "clock_80ms":
        streams["landmark_obs"] = streams["landmark_obs"].assign(
            t=streams["landmark_obs"]["t"] + 0.08
        )
    return Log(meta, {**streams, "wheels": wheels})


def _true_bearings(log: Log, obs: pd.DataFrame, mount) -> np.ndarray:
    """The true bearing of each sighting in ``obs`` from the sensor at ``mount``."""
    gt = log.ground_truth.set_index("t").loc[obs["t"]].to_numpy()
    s = _sensor_poses(gt, mount)
    lm = log.landmarks.set_index("landmark_id").loc[obs["landmark_id"]]
    return np.arctan2(lm["y"].to_numpy() - s[:, 1], lm["x"].to_numpy() - s[:, 0]) - s[:, 2]


def nees_study(n_runs: int = 30, seed: int = 0, config: MatchedConfig = STOPS) -> dict:
    """Run-averaged NEES over time for ``n_runs`` matched runs (one batch filter).

    For a consistent filter, ``n_runs * mean NEES`` at an instant is chi2(3 n_runs):
    the returned band is its two-sided 95 % interval divided by ``n_runs``.
    """
    from scipy.stats import chi2

    from ..evaluation import associate, nees
    from ..fusion.batch import run_logs

    logs = [matched_log(np.random.default_rng(seed + k), config) for k in range(n_runs)]
    out = run_logs(logs)
    rows = []
    for i, log in enumerate(logs):
        est = _frame(out["t"], out["x"][i], out["P"][i])
        rows.append(nees(associate(log.ground_truth, est)))
    ne = np.array(rows)
    avg = ne.mean(axis=0)
    lo, hi = chi2.ppf(0.025, 3 * n_runs) / n_runs, chi2.ppf(0.975, 3 * n_runs) / n_runs
    bias_err = out["x"][:, -1, 3] - config.gyro_bias_rad_s
    return {
        "t": out["t"],
        "nees_avg": avg,
        "band": (float(lo), float(hi)),
        "inside_frac": float(((avg > lo) & (avg < hi)).mean()),
        "nees_mean": float(ne.mean()),
        "bias_final_rad_s": out["x"][:, -1, 3],
        "bias_nees_mean": float(np.mean(bias_err**2 / out["P"][:, -1, 3, 3])),
    }


def _frame(t, x, P) -> pd.DataFrame:
    from ..fusion.base import COV_COLUMNS

    idx = {"cov_xx": (0, 0), "cov_xy": (0, 1), "cov_xt": (0, 2)}
    idx |= {"cov_yy": (1, 1), "cov_yt": (1, 2), "cov_tt": (2, 2)}
    est = pd.DataFrame({"t": t, "x": x[:, 0], "y": x[:, 1], "theta": x[:, 2]})
    for c in COV_COLUMNS:
        est[c] = P[:, idx[c][0], idx[c][1]]
    return est


LAB_METHODS = ("odometry", "gyrodometry", "northstar", "method1", "method2", "ekf", "ekf_coloured")


def lab_comparison(seed: int = 0, scenario: str = "exp2", methods=LAB_METHODS) -> dict:
    """The thesis's methods and the filters on one simulated run (kinematic twin).

    The run is calibrated the thesis's way first (epsilon from protractor turns, gyro
    bias from the stops: :func:`~indoorloc.experiments.fusion_thesis.simulated_run`);
    every method reads the same ``[calibration]``. Returns the log, the estimates and
    the scores (:func:`~indoorloc.experiments.fusion_thesis.score`).
    """
    import warnings

    from .fusion_thesis import run_methods, score, simulated_run

    log = simulated_run(scenario, seed)
    with warnings.catch_warnings():
        # the thesis's methods may warn about their own choices; the scores show them
        warnings.simplefilter("ignore", RuntimeWarning)
        est = run_methods(log, methods)
    return {"log": log, "estimates": est, "scores": score(log, est)}


def kidnap_study(seed: int = 0, config: MatchedConfig | None = None) -> dict:
    """Position error against time of the PF (no prior), the EKF (home prior) and the
    recommended estimator when the robot is carried away at ``kidnap_at_s``; beacon
    fixes, and landmarks only (the EKF's "lost" rule reads beacon fixes: with landmarks
    alone it has none, and only the recommended estimator's NIS monitor notices)."""
    from ..fusion.base import localize

    base = config or replace(
        STOPS, kidnap_at_s=30.0, floor_min_m=(-1.0, -1.0), floor_max_m=(2.0, 2.0)
    )
    lm = replace(
        base,
        beacon_period_s=0.0,
        landmark_period_s=0.2,
        floor_min_m=(-0.5, -0.5),
        floor_max_m=(3.5, 3.5),
    )
    out = {}
    for name, cfg, method in (
        ("pf_beacon", base, "pf"),
        ("ekf_beacon", base, "ekf"),
        ("pf_landmarks", lm, "pf"),
        ("ekf_landmarks", lm, "ekf"),
        ("recommended_landmarks", lm, "recommended"),
    ):
        log = matched_log(np.random.default_rng(seed), cfg)
        est = localize(log, method, landmarks=log.landmarks)
        gt = log.ground_truth
        e = np.hypot(est.x - np.interp(est.t, gt.t, gt.x), est.y - np.interp(est.t, gt.t, gt.y))
        out[name] = {"t": est.t.to_numpy(), "error_m": e.to_numpy()}
        k = cfg.kidnap_at_s
        after = est.t.to_numpy() > k
        ok = e.to_numpy() < 0.1
        # recovery: first time after the kidnap from which the error stays below 10 cm
        # for the next 5 s
        t_after = est.t.to_numpy()[after]
        good = ok[after]
        rec = next(
            (
                t - k
                for j, t in enumerate(t_after)
                if good[j : j + np.searchsorted(t_after[j:], t + 5.0)].all()
            ),
            math.nan,
        )
        out[name]["recovery_s"] = float(rec)
    return out


def scale_study(seeds: int = 3, scale_error: float = 0.03, duration_s: float = 60.0) -> dict:
    """Does a gyro scale-factor state pay? Heading and position RMSE with and without.

    The matched logs' gyro reads ``(1 + scale_error)`` times the true rate; the filters
    are :class:`~indoorloc.fusion.ekf.FilterpyEKF` without and with the fifth state.
    """
    from ..evaluation import evaluate
    from ..fusion.base import localize
    from ..fusion.ekf import FilterpyEKF, GyroScaleParams

    res = {"without": [], "with": []}
    for s in range(seeds):
        log = matched_log(np.random.default_rng(500 + s), replace(STOPS, duration_s=duration_s))
        g = log.gyro.copy()
        b = STOPS.gyro_bias_rad_s
        g["omega_z"] = (1.0 + scale_error) * (g["omega_z"] - b) + b
        log = Log(log.meta, {**log.streams, "gyro": g})
        for key, scale in (("without", None), ("with", GyroScaleParams())):
            est = FilterpyEKF(log.robot, log.meta, scale=scale)
            r = evaluate(log.ground_truth, localize(log, est))
            res[key].append((r["ate_rmse_m"], r["heading_rmse_deg"], r["nees_mean"]))
    summary = {}
    for key, rows in res.items():
        a = np.array(rows)
        summary[key] = {
            "ate_rmse_m": float(a[:, 0].mean()),
            "heading_rmse_deg": float(a[:, 1].mean()),
            "nees_mean": float(a[:, 2].mean()),
        }
    return {"scale_error": scale_error, "seeds": seeds, **summary}


@register("consistent-filter", "EKF consistency, thesis methods vs EKF, kidnapped robot, speed")
def consistent_filter(seed: int = 0, seeds: int = 1, quick: bool = False) -> dict:
    from ..benchmarks.fusion import fusion_rates
    from ..evaluation import json_safe

    ne = nees_study(n_runs=10 if quick else 30, seed=seed)
    lab = lab_comparison(seed + 1, scenario="exp1-x" if quick else "exp2")
    kid = kidnap_study(seed)
    return json_safe(
        {
            "nees": {k: ne[k] for k in ("band", "inside_frac", "nees_mean", "bias_nees_mean")},
            "lab": {"scenario": "exp1-x" if quick else "exp2", "scores": lab["scores"]},
            "kidnap_recovery_s": {k: v["recovery_s"] for k, v in kid.items()},
            "scale_factor": scale_study(seeds=2 if quick else 3),
            "speed": fusion_rates(quick=True),
        }
    )
