"""How a sensor describes itself in ``meta.toml``: ``[sensors.NAME]``, its mount and its noise.

Every key a ``[sensors.NAME]`` table may hold is a :class:`SensorKey` in :data:`SENSOR_KEYS`,
with its unit, its meaning, the stream kinds it applies to and, for the noise, the
estimator setting that stands in when the log is silent (read from the estimator's
dataclass, never re-typed here). The reader's warnings (:func:`check_sensors`), the noise
resolver (:mod:`indoorloc.fusion.noise`) and the book's appendix all read this one table.

A sensor produces one stream: ``stream = "..."``, by default its own name when that is a
stream's name. Older logs name their sensors after the device (``northstar``, ``camera``,
``landmark``): :data:`LEGACY_NAMES` maps those to their streams, so they keep working::

    [sensors.laser]
    stream = "landmark_obs"
    [sensors.laser.mount]
    x_m = 0.066
    y_m = 0.0
    theta_rad = 0.0
    [sensors.laser.noise]
    range_std_m = 0.03
    bearing_std_rad = 0.026

This module imports no estimator: the defaults are looked up only when asked for.
"""

from __future__ import annotations

import difflib
import importlib
from dataclasses import dataclass

from .errors import LogProblem
from .schema import MOUNT_FIELDS, STREAMS

__all__ = [
    "LEGACY_NAMES",
    "SENSOR_KEYS",
    "SensorKey",
    "check_sensor_keys",
    "check_sensor_streams",
    "keys_for",
    "sensor_mount",
    "sensor_param",
    "sensor_rate_hz",
    "sensor_stream",
    "sensor_value",
    "sensors_for",
    "sensors_markdown",
    "stated_noise",
    "streams_without_noise",
]

LEGACY_NAMES = {
    "northstar": "beacon",
    "landmarks": "landmark_obs",
    "camera": "landmark_obs",
    "landmark": "landmark_obs",
}
"""Sensor names older logs use, and the stream each produces (``landmarks`` is the map's
file too, but a sensor of that name is the landmark sensor)."""

TIMED = tuple(s for s in STREAMS if STREAMS[s].timed)


@dataclass(frozen=True)
class SensorKey:
    """One key of ``[sensors.NAME]`` (``section`` ""), or of its ``mount``/``noise``/``params``."""

    name: str
    section: str
    unit: str
    meaning: str
    streams: tuple[str, ...] = ()
    """Stream kinds the key applies to (empty: any sensor)."""
    when_silent: tuple[str, ...] = ()
    """Estimator settings used when the log does not state the key, as
    ``"module:Class.field"`` (looked up on demand), or one plain-text default."""

    def defaults(self) -> list[str]:
        """Every entry of :attr:`when_silent` as text, settings as ``Class.field = value``."""
        out = []
        for ref in self.when_silent:
            if not ref.startswith("indoorloc."):
                out.append(ref)
                continue
            module, attr = ref.split(":")
            obj = importlib.import_module(module)
            cls, *fields = attr.split(".")
            value = getattr(obj, cls)()
            for f in fields:
                value = getattr(value, f)
            out.append(f"`{attr}` = {_fmt(value)}")
        return out


_EKF = "indoorloc.fusion.ekf:"
_PF = "indoorloc.fusion.pf:"
_ODO = ("odometry", "wheels")

SENSOR_KEYS: tuple[SensorKey, ...] = (
    SensorKey("stream", "", "-", "the stream the sensor produces", (),
              ("its name, when that names a stream (northstar: beacon; camera, landmark: "
               "landmark_obs)",)),
    SensorKey("rate_hz", "", "Hz", "sample rate: turns a per-sample std into a noise per "
              "second", (), ("the stream's median rate in the log",)),
    SensorKey("model", "", "-", "the sensor's model or make (for the reader)"),
    SensorKey("note", "", "-", "free text"),
    SensorKey("logged", "", "-", "false: on the robot, but its readings are not in the log",
              (), ("true",)),
    SensorKey("sampling", "", "-", "what a gyro sample is: the rate at its instant "
              "(instant) or the mean since the previous sample (interval_mean)",
              ("gyro",), ("instant",)),
    SensorKey("markers", "", "-", "the marker map: id -> x_m, y_m, theta_rad and the "
              "covariance c00..c22", ("beacon",)),
    SensorKey("latency_s", "params", "s", "age of a reading when it is stamped",
              ("beacon",), (_EKF + "EKFParams.beacon_latency_s",)),
    *(SensorKey(k, "mount", "m" if k != "theta_rad" else "rad",
                f"{k[:-2] if k != 'theta_rad' else 'yaw'} of the sensor in the base frame",
                (), ("0",)) for k in MOUNT_FIELDS),
    SensorKey("v_std_m_s", "noise", "m/s", "std of one sample's forward speed, independent "
              "from sample to sample", _ODO,
              (_EKF + "EKFParams.travel_var_m2_per_m",
               _PF + "PFParams.motion.travel_var_m2_per_m")),
    SensorKey("omega_std_rad_s", "noise", "rad/s", "std of one sample's yaw rate from the "
              "wheels, independent from sample to sample", _ODO,
              (_EKF + "EKFParams.wheel_heading_var_rad2_per_m",
               _EKF + "EKFParams.wheel_heading_var_rad2_per_rad")),
    SensorKey("noise_density_rad_s_rthz", "noise", "rad/s/√Hz", "white rate-noise density "
              "(angle random walk)", ("gyro",),
              (_EKF + "EKFParams.gyro_rate_var_rad2_s", _EKF + "EKFParams.gyro_sample_std_rad_s")),
    SensorKey("bias_rad_s", "noise", "rad/s", "the gyro's bias (reading at rest), subtracted "
              "where [calibration] gives no gyro_bias_rad_s", ("gyro",),
              ("indoorloc.fusion.odometry:Calibration.gyro_bias_rad_s",
               _PF + "PFParams.gyro_bias_rad_s")),
    SensorKey("bias_std_rad_s", "noise", "rad/s", "uncertainty of that bias", ("gyro",),
              (_EKF + "EKFParams.initial_bias_std_rad_s",
               "indoorloc.fusion.methods:Method2Params.yaw_bias_sigma_rad_s")),
    SensorKey("scale_std", "noise", "-", "std of the gyro's scale-factor error B_s (Eq. 10): "
              "the filter's heading variance per radian turned is its square, or, where the "
              "log states it, the recommended filter carries it as a state (Eq. 11)",
              ("gyro",), (_EKF + "EKFParams.gyro_scale_var_per_rad",
                          _EKF + "GyroScaleParams.std")),
    SensorKey("scale_corr_time_s", "noise", "s", "correlation time T_s of that error's "
              "Gauss-Markov drift (Eq. 11)", ("gyro",),
              (_EKF + "GyroScaleParams.time_constant_s",)),
    SensorKey("xy_std_m", "noise", "m", "std of a fix's x and y", ("beacon",),
              (_EKF + "BeaconNoise.xy_std_m",)),
    SensorKey("theta_std_rad", "noise", "rad", "std of a fix's heading", ("beacon",),
              (_EKF + "BeaconNoise.theta_std_rad",)),
    SensorKey("knee_m", "noise", "m", "distance from the beacon origin past which the "
              "errors grow", ("beacon",), (_EKF + "BeaconNoise.knee_m",)),
    SensorKey("xy_growth_m_per_m2", "noise", "m/m²", "growth of the x, y std with the "
              "squared distance past the knee (0 when xy_std_m is stated alone)", ("beacon",),
              (_EKF + "BeaconNoise.xy_growth_m_per_m2",)),
    SensorKey("theta_growth_rad_per_m2", "noise", "rad/m²", "the same for the heading std "
              "(0 when theta_std_rad is stated alone)", ("beacon",),
              (_EKF + "BeaconNoise.theta_growth_rad_per_m2",)),
    SensorKey("range_std_m", "noise", "m", "std of a range, at least (0 when range_rel_std "
              "is stated alone)", ("landmark_obs",), (_EKF + "EKFParams.landmark_range_std_m",)),
    SensorKey("range_rel_std", "noise", "-", "std of a range as a share of the range; the "
              "std is the larger of the two (0 when range_std_m is stated alone)",
              ("landmark_obs",), (_EKF + "EKFParams.landmark_range_rel",)),
    SensorKey("bearing_std_rad", "noise", "rad", "std of a bearing", ("landmark_obs",),
              (_EKF + "EKFParams.landmark_bearing_std_rad",)),
)  # fmt: skip
"""Every key of a ``[sensors.NAME]`` table the reader knows."""

SECTIONS = ("", "mount", "noise", "params")
"""Sub-tables of a sensor; ``params`` also holds a model's own parameters, unchecked."""


def keys_for(stream: str | None, section: str) -> list[SensorKey]:
    """The keys ``section`` of a sensor producing ``stream`` may hold."""
    return [
        k
        for k in SENSOR_KEYS
        if k.section == section and (not k.streams or stream is None or stream in k.streams)
    ]


def sensor_stream(name: str, spec: dict) -> str | None:
    """The stream sensor ``name`` produces: ``stream``, else its (legacy) name, else None."""
    if isinstance(spec, dict) and "stream" in spec:
        return str(spec["stream"])
    if name in LEGACY_NAMES:
        return LEGACY_NAMES[name]
    return name if name in STREAMS else None


def _sensors(meta: dict | None) -> dict:
    sensors = (meta or {}).get("sensors") or {}
    return sensors if isinstance(sensors, dict) else {}


def sensors_for(meta: dict | None, stream: str) -> list[tuple[str, dict]]:
    """(name, table) of every sensor producing ``stream``, the preferred first: the one
    named after the stream, then the legacy names in :data:`LEGACY_NAMES`' order, then
    the others in the order meta.toml lists them. ``stream`` may also be a sensor's name
    (``northstar``, or ``sonar``, which produces no stream of the log format)."""
    asked, stream = stream, LEGACY_NAMES.get(stream, stream)
    found = [
        (n, s)
        for n, s in _sensors(meta).items()
        if isinstance(s, dict) and (sensor_stream(n, s) == stream or n == asked)
    ]
    rank = [stream, *(n for n, s in LEGACY_NAMES.items() if s == stream)]
    found.sort(key=lambda item: rank.index(item[0]) if item[0] in rank else len(rank))
    return found


def sensor_value(meta: dict | None, stream: str, section: str, key: str, default=None):
    """``key`` of ``[sensors.NAME.<section>]`` (``section`` "" for the sensor's own table)
    of the first sensor behind ``stream`` that gives it, else ``default``."""
    for _, spec in sensors_for(meta, stream):
        table = spec.get(section) if section else spec
        if isinstance(table, dict) and key in table:
            return table[key]
    return default


def sensor_mount(meta: dict | None, *streams: str) -> tuple[float, float, float]:
    """Mounting pose (x_m, y_m, theta_rad) in the base frame of the sensor behind the first
    of ``streams`` (a stream, or a legacy sensor name) that has one; the identity when none
    does: a sensor without a mount sits on the base frame."""
    for stream in streams:
        for _, spec in sensors_for(meta, stream):
            m = spec.get("mount")
            if isinstance(m, dict) and m:
                return float(m["x_m"]), float(m["y_m"]), float(m["theta_rad"])
    return 0.0, 0.0, 0.0


def sensor_param(meta: dict | None, stream: str, key: str, default):
    """``[sensors.<name>.params] key`` of the sensor behind ``stream``, else ``default``."""
    return sensor_value(meta, stream, "params", key, default)


def sensor_rate_hz(meta: dict | None, stream: str) -> float | None:
    """The stated ``rate_hz`` of the sensor behind ``stream`` (None when not stated)."""
    value = sensor_value(meta, stream, "", "rate_hz")
    return None if value is None else float(value)


def stated_noise(meta: dict | None, stream: str) -> dict[str, float]:
    """The noise keys the log states for the sensor behind ``stream`` (first sensor wins
    key by key), as floats; an unknown key is left out (validate warns of it)."""
    known = {k.name for k in keys_for(stream, "noise")}
    out: dict[str, float] = {}
    for name, spec in sensors_for(meta, stream):
        table = spec.get("noise")
        if not isinstance(table, dict):
            continue
        for key, value in table.items():
            if key in known and key not in out:
                if isinstance(value, bool) or not isinstance(value, int | float) or value < 0:
                    raise ValueError(
                        f"meta.toml: sensors.{name}.noise.{key}: must be a number >= 0, "
                        f"found {value!r}"
                    )
                out[key] = float(value)
    return out


def streams_without_noise(meta: dict | None, present) -> list[str]:
    """The streams among ``present`` that noise keys apply to but whose sensor states none
    (their estimators fall back on their defaults): for a report's warnings."""
    kinds = {s for k in SENSOR_KEYS if k.section == "noise" for s in k.streams}
    return [s for s in present if s in kinds and not stated_noise(meta, s)]


# --------------------------------------------------------------------------- validate


def check_sensor_keys(meta: dict, file: str = "meta.toml", line=None) -> list[LogProblem]:
    """Warnings on unknown keys under ``[sensors.*]`` (with a "did you mean") or an unknown
    stream; errors on a noise value that is not a number >= 0. ``line(section, key)``
    gives the 1-based line of a key in meta.toml (None: unknown)."""
    line = line or (lambda section, key: None)
    problems: list[LogProblem] = []
    for name, spec in _sensors(meta).items():
        if not isinstance(spec, dict):
            continue  # reported by the reader's own check
        where = f"sensors.{name}"
        stream = sensor_stream(name, spec)
        if stream is not None and stream not in STREAMS:
            problems.append(
                _unknown(file, line(where, "stream"), f"{where}.stream", stream, TIMED, "stream")
            )
            stream = None
        known = [k.name for k in keys_for(stream, "")] + [s for s in SECTIONS if s]
        for key in spec:
            if key not in known:
                problems.append(
                    _unknown(file, line(where, key), f"{where}.{key}", key, known, "key")
                )
        noise = spec.get("noise", {})
        if not isinstance(noise, dict):
            problems.append(
                LogProblem(file, line(where, "noise"), f"{where}.noise", "must be a table")
            )
            continue
        valid = [k.name for k in keys_for(stream, "noise")]
        for key, value in noise.items():
            field, at = f"{where}.noise.{key}", line(f"{where}.noise", key)
            if key not in valid:
                kind = f" for a {stream} sensor" if stream else ""
                problems.append(_unknown(file, at, field, key, valid, "noise key", kind))
            elif isinstance(value, bool) or not isinstance(value, int | float):
                problems.append(LogProblem(file, at, field, f"must be a number, found {value!r}"))
            elif not value >= 0:
                problems.append(LogProblem(file, at, field, f"must be >= 0, found {value!r}"))
    return problems


def check_sensor_streams(meta: dict, present: set[str], file: str = "meta.toml"):
    """Warnings: a sensor whose stream the log lacks (``present``: the log's streams), a
    sensor that names no stream, two sensors of one stream."""
    problems: list[LogProblem] = []
    claimed: dict[str, str] = {}
    for name, spec in _sensors(meta).items():
        if not isinstance(spec, dict) or not spec.get("logged", True):
            continue
        where, stream = f"sensors.{name}", sensor_stream(name, spec)
        if stream is None:
            msg = f"which stream does it produce? add stream = one of {', '.join(TIMED)}"
            problems.append(LogProblem(file, None, where, msg + " (or logged = false)", True))
        elif stream in STREAMS and stream not in present:
            msg = f"its stream {stream} is not in the log ({STREAMS[stream].file} missing)"
            problems.append(LogProblem(file, None, where, msg, True))
        if stream in claimed:
            msg = f"a second sensor of {stream}: sensors.{claimed[stream]} is read first"
            problems.append(LogProblem(file, None, where, msg, True))
        elif stream is not None:
            claimed[stream] = name
    return problems


def _unknown(file, line, field, key, known, what, kind="") -> LogProblem:
    close = difflib.get_close_matches(key, list(known), n=1, cutoff=0.5)
    hint = f": did you mean {close[0]!r}?" if close else f"; known: {', '.join(known) or 'none'}"
    return LogProblem(file, line, field, f"unknown {what}{kind}{hint}", warning=True)


# --------------------------------------------------------------------------- the appendix


def sensors_markdown() -> str:
    """Every key of :data:`SENSOR_KEYS` as a Markdown table (the book's appendix)."""
    lines = [
        "| key | unit | streams | when the log is silent | meaning |",
        "|---|---|---|---|---|",
    ]
    for k in SENSOR_KEYS:
        table = f"[sensors.NAME.{k.section}]" if k.section else "[sensors.NAME]"
        silent = "; ".join(k.defaults())
        streams = ", ".join(k.streams) if k.streams else "any"
        lines.append(
            f"| `{table} {k.name}` | {k.unit} | {streams} | {silent or '–'} | {k.meaning} |"
        )
    return "\n".join(lines)


def _fmt(v) -> str:
    return f"{v:.4g}" if isinstance(v, float) else repr(v)
