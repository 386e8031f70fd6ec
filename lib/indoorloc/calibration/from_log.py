"""What a log can calibrate about its own robot, estimated from the log alone.

One function, :func:`calibrate_log`, used by the recommended estimator
(:mod:`indoorloc.fusion.recommended`) where a log has no ``[calibration]`` table; the
``indoorloc calibrate`` command is meant to print and write the same result. Each step
reuses the calibration already in the library:

* **gyro bias** at standstill (thesis Sec. 4.3): the mean of every gyro sample in a
  still stretch (no wheel count, or a zero odometry speed, for at least
  :data:`~indoorloc.calibration.realdata.MIN_STILL_S`;
  :func:`~indoorloc.calibration.realdata.still_stretches`,
  :func:`~indoorloc.calibration.gyro.bias_from_stationary`);
* **commanded velocities** (``[source] odometry_is_commands``) with landmark sightings:
  the commands' delay and speed and turn scales
  (:func:`~indoorloc.fusion.ekf.calibrate_commands`), written as the wheel scales
  ``c_left = c_right = v_scale`` and ``epsilon = v_scale / omega_scale`` that every
  estimator applies to odometry (Eq. 8), and the delay as ``odometry_delay_s``;
* **fix sensor mount** where the log says it does not state it (``[source]
  beacon_mount_stated = false``) and the fixes carry the marker in the sensor's frame
  (:func:`~indoorloc.calibration.mount.calibrate_mount`).
"""

from __future__ import annotations

import copy

import numpy as np

from ..logs import Log

__all__ = ["calibrate_log", "calibrated_meta", "mount_unstated"]


def mount_unstated(log: Log) -> bool:
    """Whether the log's fix sensor has a mount to calibrate (not stated, marker columns)."""
    from .mount import MARKER_COLUMNS

    b = log.beacon
    stated = log.meta.get("source", {}).get("beacon_mount_stated", True)
    return b is not None and not stated and all(c in b for c in MARKER_COLUMNS)


def _calibrate_commands(log: Log):
    try:  # the calibration package's own module, where the calibration work moves it
        from .commands import calibrate_commands
    except ImportError:
        from ..fusion.ekf import calibrate_commands
    return calibrate_commands(log)


def calibrate_log(log: Log) -> dict:
    """Calibration of ``log`` from its own streams.

    Returns
    -------
    dict
        ``"calibration"``: keys of a ``[calibration]`` table (``gyro_bias_rad_s`` and its
        ``gyro_bias_std_rad_s``; for commands ``c_left``, ``c_right``, ``epsilon``,
        ``odometry_delay_s``); ``"mounts"``: ``{sensor: {x_m, y_m, theta_rad}}`` for
        sensors whose mount was estimated; ``"steps"``: what each step found, for a
        report (pairs used, scales, the still time).
    """
    from .gyro import bias_from_stationary
    from .realdata import still_stretches

    cal: dict = {}
    steps: dict = {}
    mounts: dict = {}
    motion = log.odometry is not None or log.wheels is not None
    if log.gyro is not None and motion:
        spans = still_stretches(log)
        if spans:
            g = log.gyro
            idx = np.concatenate([np.arange(a, b) for a, b in spans])
            est = bias_from_stationary(g["t"].to_numpy()[idx], g["omega_z"].to_numpy()[idx])
            cal["gyro_bias_rad_s"] = est.bias_rad_s
            cal["gyro_bias_std_rad_s"] = est.std_rad_s
            steps["gyro_bias"] = {"still_s": float(sum(
                g["t"].iloc[b - 1] - g["t"].iloc[a] for a, b in spans
            )), "samples": int(idx.size)}  # fmt: skip
    src = log.meta.get("source", {})
    if src.get("odometry_is_commands") and log.landmark_obs is not None:
        c = _calibrate_commands(log)
        cal.update(
            c_left=c.v_scale,
            c_right=c.v_scale,
            epsilon=c.v_scale / c.omega_scale,
            odometry_delay_s=c.delay_s,
        )
        steps["commands"] = {
            "delay_s": c.delay_s, "v_scale": c.v_scale, "omega_scale": c.omega_scale,
            "pairs": c.pairs,
        }  # fmt: skip
    if mount_unstated(log):
        from .mount import calibrate_mount

        m = calibrate_mount(log)
        mounts["beacon"] = {"x_m": m.x_m, "y_m": m.y_m, "theta_rad": m.theta_rad}
        steps["mount"] = {**mounts["beacon"], "delay_s": m.delay_s, "pairs": m.pairs}
    return {"calibration": cal, "mounts": mounts, "steps": steps}


def calibrated_meta(meta: dict, result: dict) -> dict:
    """A copy of ``meta`` with :func:`calibrate_log`'s result written in.

    Keys already in the log's ``[calibration]`` win (a stated calibration is not
    overwritten); estimated mounts replace the unstated ones.
    """
    out = copy.deepcopy(meta or {})
    out["calibration"] = {**result.get("calibration", {}), **out.get("calibration", {})}
    sensors = out.setdefault("sensors", {})
    for name, mount in result.get("mounts", {}).items():
        sensors.setdefault(name, {})["mount"] = dict(mount)
    return out
