"""The log's stated sensor noise, applied to an estimator's settings; measurement noise, built once.

A log states its sensors' noise in ``[sensors.NAME.noise]`` (the keys, units and
defaults are :data:`indoorloc.logs.sensors.SENSOR_KEYS`). :func:`resolve` turns what a
log states into the settings of an estimator (:class:`~indoorloc.fusion.ekf.EKFParams`,
:class:`~indoorloc.fusion.pf.PFParams`, ...), so that every estimator reads one
statement of the noise; where the log is silent the dataclass's value stays.

The conversions. A sample of a rate (a speed, a yaw rate) is its mean over its interval
``T = 1 / f_s``; a white error of std ``sigma`` from sample to sample adds
``sigma^2 T^2`` of variance per sample to what is integrated from it, that is

    q = sigma^2 / f_s        per second,                                    (N1)

the square of the noise density ``sigma / sqrt(f_s)``. A gyro's rate-noise density
``N`` (rad/s/sqrt(Hz)) is that density: its angle random walk is ``N^2`` rad^2/s and one
sample at ``f_s`` has std ``N sqrt(f_s)`` (the simulator's gyro, Allan's sigma^2(tau) =
N^2 / tau at tau = T):

    gyro_rate_var_rad2_s = N^2,        gyro_sample_std_rad_s = N sqrt(f_s).      (N2)

A gyro's stated scale-factor spread ``sigma_s`` (``scale_std``) turns a turn through
``A`` rad by ``sigma_s A``: the plain filter spreads ``sigma_s^2`` over each radian
turned (``gyro_scale_var_per_rad``, a random walk in the angle turned), a filter with the
``gyro_scale`` state takes it (and ``scale_corr_time_s``) as that state's prior.

The wheels' stated speed noise replaces the filters' per-metre travel and heading noise
by (N1) per second; a beacon's stated std replaces :class:`~indoorloc.fusion.ekf.BeaconNoise`'s
(flat unless the growth with distance is stated too); a landmark sensor's range std is
``max(range_std_m, range_rel_std * range)`` (Eq. N3 of :func:`landmark_variances`).

``f_s`` is ``[sensors.NAME] rate_hz`` where the log states it, else the stream's median
rate in the log (:func:`with_sample_rates`, which :func:`~indoorloc.fusion.base.make`
applies).

The measurement noise of each update, built here for every estimator that applies it
(EKF and its variants, UKF, particle filter, batch EKF): :func:`beacon_variances`,
:func:`landmark_variances`.
"""

from __future__ import annotations

import copy
import math
from dataclasses import replace

import numpy as np

from ..logs.sensors import sensor_rate_hz, sensors_for, stated_noise
from .params import keep_given

__all__ = [
    "beacon_variances",
    "landmark_variances",
    "motion_stream",
    "per_second_var",
    "resolve",
    "stated_gyro_bias",
    "with_sample_rates",
]

_SPEED_KEYS = ("v_std_m_s", "omega_std_rad_s")
RATE_KEYS = {"odometry": _SPEED_KEYS, "wheels": _SPEED_KEYS, "gyro": ("noise_density_rad_s_rthz",)}
"""Noise keys whose conversion needs the stream's sample rate."""


def per_second_var(std: float, rate_hz: float) -> float:
    """Eq. N1: variance per second integrated from samples of white error ``std`` at ``rate_hz``."""
    return std * std / rate_hz


def motion_stream(meta: dict | None) -> str:
    """The motion stream whose sensor states the noise: the first of wheels and odometry
    that states noise, else that states a rate, else that has a sensor, else odometry."""
    tests = (
        lambda s: bool(stated_noise(meta, s)),
        lambda s: sensor_rate_hz(meta, s) is not None,
        lambda s: bool(sensors_for(meta, s)),
    )
    for test in tests:
        for s in ("wheels", "odometry"):
            if test(s):
                return s
    return "odometry"


def _rate(meta: dict | None, stream: str, key: str) -> float:
    f = sensor_rate_hz(meta, stream)
    if f is None or not f > 0:
        raise ValueError(
            f"meta.toml: sensors: {stream}'s noise {key} needs the sample rate: give "
            f"rate_hz in the {stream} sensor's table (localize reads it from the log)"
        )
    return f


def with_sample_rates(log) -> dict:
    """``log.meta``, with ``rate_hz`` measured from the log (median step) for each stream
    whose stated noise needs it (:data:`RATE_KEYS`; a gyro's density also needs the
    motion stream's, for the thesis's filter) and that states none; the meta itself
    when none is missing."""
    meta = log.meta
    gyro_density = "noise_density_rad_s_rthz" in stated_noise(meta, "gyro")
    missing = [
        s
        for s, keys in RATE_KEYS.items()
        if s in log.streams
        and len(log.streams[s]) > 1
        and (set(keys) & set(stated_noise(meta, s)) or (gyro_density and s != "gyro"))
        and sensor_rate_hz(meta, s) is None
    ]
    if not missing:
        return meta
    meta = copy.deepcopy(meta)
    sensors = meta.setdefault("sensors", {})
    for s in missing:
        name = next((n for n, _ in sensors_for(meta, s)), s)
        dt = np.diff(log.streams[s]["t"].to_numpy(dtype=float))
        sensors.setdefault(name, {})["rate_hz"] = float(1.0 / np.median(dt[dt > 0]))
    return meta


def stated_gyro_bias(meta: dict | None, default: float) -> float:
    """``[calibration] gyro_bias_rad_s`` if given, else the gyro's stated ``bias_rad_s``,
    else ``default``."""
    cal = (meta or {}).get("calibration") or {}
    if "gyro_bias_rad_s" in cal:
        return float(cal["gyro_bias_rad_s"])
    return stated_noise(meta, "gyro").get("bias_rad_s", default)


# --------------------------------------------------------------------------- resolve


def resolve(meta: dict | None, params, robot=None):
    """``params`` with the noise ``meta`` states applied; unchanged where the log is silent.

    ``params`` is any of :class:`~indoorloc.fusion.ekf.EKFParams`,
    :class:`~indoorloc.fusion.ekf.BeaconNoise`, :class:`~indoorloc.fusion.ekf.GyroScaleParams`,
    :class:`~indoorloc.fusion.pf.PFParams`,
    :class:`~indoorloc.fusion.methods.Method2Params`,
    :class:`~indoorloc.fusion.gyrodometry.ThesisKFParams` (which needs ``robot`` for the
    wheelbase). The log's stated values win over the dataclass's, also over a variant's
    own settings (``ekf_scale``'s range noise); a value set by ``--param``
    (:func:`indoorloc.fusion.params.override`) wins over the log's.
    """
    apply = _RESOLVERS.get(type(params).__name__)
    if apply is None:
        raise TypeError(f"no stated noise applies to {type(params).__name__}")
    return keep_given(params, apply(meta, params, robot))


def _ekf(meta, p, robot=None):
    odo, gyro = motion_stream(meta), stated_noise(meta, "gyro")
    motion = stated_noise(meta, odo)
    ch: dict = {"beacon": _beacon(meta, p.beacon), **_landmark(meta, p)}
    if "v_std_m_s" in motion:  # Eq. N1 replaces the per-metre travel noise
        f = _rate(meta, odo, "v_std_m_s")
        ch.update(
            travel_var_m2_per_m=0.0, travel_var_m2_per_s=per_second_var(motion["v_std_m_s"], f)
        )
    if "omega_std_rad_s" in motion:
        f = _rate(meta, odo, "omega_std_rad_s")
        ch.update(
            wheel_heading_var_rad2_per_m=0.0,
            wheel_heading_var_rad2_per_rad=0.0,
            wheel_heading_var_rad2_per_s=per_second_var(motion["omega_std_rad_s"], f),
        )
    if "noise_density_rad_s_rthz" in gyro:  # Eq. N2
        n = gyro["noise_density_rad_s_rthz"]
        f = _rate(meta, "gyro", "noise_density_rad_s_rthz")
        ch.update(gyro_rate_var_rad2_s=n * n, gyro_sample_std_rad_s=n * math.sqrt(f))
    if "bias_std_rad_s" in gyro:
        ch["initial_bias_std_rad_s"] = gyro["bias_std_rad_s"]
    if "scale_std" in gyro:  # a scale error s turns a turn of A rad by s A (Eq. 10)
        ch["gyro_scale_var_per_rad"] = gyro["scale_std"] ** 2
    return replace(p, **ch)


def _gyro_scale(meta, p, robot=None):
    g = stated_noise(meta, "gyro")
    ch = {"std": g["scale_std"]} if "scale_std" in g else {}
    if "scale_corr_time_s" in g:
        ch["time_constant_s"] = g["scale_corr_time_s"]
    return replace(p, **ch)


def _beacon(meta, b, robot=None):
    s = stated_noise(meta, "beacon")
    ch = {k: s[k] for k in ("xy_std_m", "theta_std_rad", "knee_m") if k in s}
    for std, growth in (
        ("xy_std_m", "xy_growth_m_per_m2"),
        ("theta_std_rad", "theta_growth_rad_per_m2"),
    ):
        if growth in s:
            ch[growth] = s[growth]
        elif std in s:
            ch[growth] = 0.0  # a stated std is flat unless its growth is stated too
    return replace(b, **ch) if ch else b


def _landmark(meta, p) -> dict:
    s = stated_noise(meta, "landmark_obs")
    ch = {}
    if "range_std_m" in s or "range_rel_std" in s:  # one stated alone: the other is 0
        ch["landmark_range_std_m"] = s.get("range_std_m", 0.0)
        ch["landmark_range_rel"] = s.get("range_rel_std", 0.0)
    if "bearing_std_rad" in s:
        ch["landmark_bearing_std_rad"] = s["bearing_std_rad"]
    return ch


def _pf(meta, p, robot=None):
    ch = {"motion": _ekf(meta, p.motion), "beacon": _beacon(meta, p.beacon), **_landmark(meta, p)}
    ch["gyro_bias_rad_s"] = stated_noise(meta, "gyro").get("bias_rad_s", p.gyro_bias_rad_s)
    return replace(p, **ch)


def _method2(meta, p, robot=None):
    b, g = stated_noise(meta, "beacon"), stated_noise(meta, "gyro")
    ch = {}
    if "xy_std_m" in b:
        ch["northstar_sigma_m"] = b["xy_std_m"]
    if "noise_density_rad_s_rthz" in g:  # the heading's random walk, rad/sqrt(s) (Eq. N2)
        ch["yaw_sigma_rad_per_sqrt_s"] = g["noise_density_rad_s_rthz"]
    if "bias_std_rad_s" in g:
        ch["yaw_bias_sigma_rad_s"] = g["bias_std_rad_s"]
    return replace(p, **ch)


def _thesis_kf(meta, p, robot=None):
    """R of the thesis's rate filter: each wheel's speed variance implied by the body
    velocity's, ``sigma_v^2 + (D sigma_omega / 2)^2`` (V_L,R = v -+ D omega / 2; the two
    share an error the diagonal R leaves out), and the gyro's mean over one wheel cycle,
    ``N^2 f_wheels`` (Eq. N1 over the cycle)."""
    odo = motion_stream(meta)
    m, g = stated_noise(meta, odo), stated_noise(meta, "gyro")
    r = list(p.r_diag)
    if "v_std_m_s" in m or "omega_std_rad_s" in m:
        if robot is None:
            raise ValueError("resolve: ThesisKFParams needs the robot (its wheelbase)")
        half = 0.5 * robot.wheelbase_m * m.get("omega_std_rad_s", 0.0)
        var = m.get("v_std_m_s", 0.0) ** 2 + half * half
        r[0] = r[1] = var / p.speed_unit_m_s**2
    if "noise_density_rad_s_rthz" in g:
        r[2] = g["noise_density_rad_s_rthz"] ** 2 * _rate(meta, odo, "noise_density_rad_s_rthz")
    return replace(p, r_diag=tuple(r))


_RESOLVERS = {
    "EKFParams": _ekf,
    "BeaconNoise": _beacon,
    "PFParams": _pf,
    "GyroScaleParams": _gyro_scale,
    "Method2Params": _method2,
    "ThesisKFParams": _thesis_kf,
}


# --------------------------------------------------------------------------- measurement noise


def beacon_variances(beacon, sx, sy, row: dict | None = None, factor: float = 1.0):
    """Variances (x, y, theta) of a beacon fix read by a sensor at (``sx``, ``sy``).

    The fix's own ``var_x``, ``var_y``, ``var_theta`` columns when ``row`` has them (they
    win), else ``beacon`` (a :class:`~indoorloc.fusion.ekf.BeaconNoise`) at that place;
    times ``factor`` (:attr:`~indoorloc.fusion.ekf.EKFParams.fix_var_factor`). Floats or
    arrays (one entry per filter or particle).
    """
    if row is not None and "var_x" in row:
        vx, vy, vt = (np.asarray(row[k], dtype=float) for k in ("var_x", "var_y", "var_theta"))
        if vx.ndim == 0:
            vx, vy, vt = float(vx), float(vy), float(vt)
    else:
        sxy, sth = beacon.std(sx, sy)
        vx = vy = sxy * sxy
        vt = sth * sth
    return factor * vx, factor * vy, factor * vt


def landmark_variances(p, range_m, factor: float = 1.0):
    """Variances (range, bearing) of a landmark sighting at ``range_m``:

        sigma_r = max(range_std_m, range_rel_std * r)                           (N3)

    from ``p``'s ``landmark_range_std_m``, ``landmark_range_rel`` and
    ``landmark_bearing_std_rad`` (EKFParams and PFParams), times ``factor``."""
    sr = np.maximum(p.landmark_range_std_m, p.landmark_range_rel * range_m)
    if np.ndim(sr) == 0:
        sr = float(sr)
    return factor * sr * sr, factor * p.landmark_bearing_std_rad**2
