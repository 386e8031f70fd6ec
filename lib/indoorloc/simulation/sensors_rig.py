"""The robot's sensors, each sampled at its own rate from the simulated truth.

An engine (:mod:`.pybullet_lab` or :mod:`.kinematic`) produces the true state at every
physics step: pose of the base frame, body yaw rate and the two wheel-joint angles.
:class:`SensorRig` picks, for every sensor, the physics steps at which that sensor
samples and feeds the sensor model of :mod:`indoorloc.sensors`:

==============  ======================  =============================================
stream          sampled from            model
==============  ======================  =============================================
wheels          wheel-joint angles      ``WheelEncoder`` (cumulative ticks), 10 Hz
odometry        the same ticks          Eq. 1-2, 5, 7 with the *nominal* parameters
gyro            body yaw rate           ``Gyro`` at ``GyroParams.rate_hz``
beacon          detector pose           ``Northstar`` at ``NorthstarParams.rate_hz``
sonar           sonar-ring pose         ``SonarRing`` + the engine's ray cast
ground_truth    base-frame pose         none (the simulator's truth), 50 Hz
==============  ======================  =============================================

Sensor models are run lazily: samples of the truth wait in a buffer until someone
asks for a reading (:meth:`SensorRig.latest`, :meth:`SensorRig.new_messages`, or
:meth:`SensorRig.to_log`). The models are stateful and chunkable, each has its own
random stream, so the readings do not depend on when they are asked for, and an
open-loop Monte Carlo run costs one model call per sensor.

Sonar readings are for online use (safe mode); the log format has no sonar stream,
so :meth:`SensorRig.to_log` leaves them out and says so in ``meta.toml``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, is_dataclass
from fractions import Fraction
from functools import lru_cache

import numpy as np
import pandas as pd

from ..geometry import compose
from ..logs import FORMAT_VERSION, STREAMS, Log, Message
from ..robot import DiffDriveParams

__all__ = [
    "Mount",
    "RigConfig",
    "SensorModels",
    "SensorRig",
    "build_sensor_models",
    "due_steps",
    "gyro_noise",
]


@dataclass(frozen=True)
class Mount:
    """Mounting pose of a sensor in the base frame (metres, radians)."""

    x_m: float = 0.0
    y_m: float = 0.0
    theta_rad: float = 0.0

    def as_array(self) -> np.ndarray:
        return np.array([self.x_m, self.y_m, self.theta_rad])


@dataclass(frozen=True)
class RigConfig:
    """Which sensors the simulated robot carries, where, and how often it logs them."""

    wheels_rate_hz: float = 10.0
    """Encoder and odometry rate: the P3-DX reports its state every 100 ms (SIP cycle)."""
    ground_truth_rate_hz: float = 50.0
    """Truth rate in the log: fine enough to interpolate at any sensor's time stamp."""
    gyro: bool = True
    """Fit the yaw-rate gyro (thesis Sec. 4.3)."""
    northstar: bool = True
    """Fit the Northstar detector (thesis Sec. 2.1.2.2); its projectors are the world's."""
    sonar: bool = True
    """Fit the front sonar ring (safe mode, thesis Sec. 3.3); online only, not logged."""
    gyro_mount: Mount = Mount()
    """The gyro sits on the base plate; a yaw rate does not depend on where."""
    northstar_mount: Mount = Mount(-0.10, 0.0, 0.0)
    """Detector on the top plate 10 cm behind the axle: a lever arm estimators must use."""
    sonar_mount: Mount = Mount()
    """The ring's own layout is in ``SonarParams``; this moves the whole ring."""
    encoder_params: object = None
    """``EncoderParams`` (None: the model's defaults)."""
    gyro_params: object = None
    """``GyroParams`` (None: the model's defaults, fitted to the thesis's gyro)."""
    northstar_params: object = None
    """``NorthstarParams`` (None: the model's fitted defaults, the world's ceiling)."""
    sonar_params: object = None
    """``SonarParams`` (None: the P3-DX front ring)."""


@dataclass
class SensorModels:
    """The sensor-model objects a rig samples (any of them None = not fitted).

    Tests can pass stand-ins with the same ``measure`` signatures.
    """

    encoder_left: object = None
    """``measure(wheel_angle_rad, t_s=None) -> cumulative ticks``; required."""
    encoder_right: object = None
    gyro: object = None
    """``measure(t_s, yaw_rate_rad_s) -> omega_z``."""
    gyro_rate_hz: float = 10.0
    northstar: object = None
    """``measure(t_s, detector_pose_xyt) -> DataFrame`` of fixes."""
    northstar_rate_hz: float = 10.0
    sonar: object = None
    """``measure(pose_xyt, ray_cast) -> ranges``."""
    sonar_rate_hz: float = 25.0 / 8.0
    notes: dict = field(default_factory=dict)
    """Each model's parameters, copied into ``meta.toml``."""


def build_sensor_models(
    config: RigConfig, robot_true: DiffDriveParams, world, seed_sequence: np.random.SeedSequence
) -> SensorModels:
    """The library's sensor models, each with its own random stream spawned from the seed.

    The encoders are geared to the *true* robot (a ratio is a ratio); their counts turn
    into distance with the nominal wheel size later, in the odometry.
    """
    from ..sensors.encoder import EncoderParams, WheelEncoder

    rng_l, rng_r, rng_g, rng_n, rng_s = (np.random.default_rng(s) for s in seed_sequence.spawn(5))
    enc_params = config.encoder_params or EncoderParams()
    models = SensorModels(
        encoder_left=WheelEncoder(enc_params, robot_true.gear_ratio, rng_l),
        encoder_right=WheelEncoder(enc_params, robot_true.gear_ratio, rng_r),
    )
    models.notes["encoder"] = _params_dict(enc_params)
    if config.gyro:
        from ..sensors.gyro import Gyro, GyroParams

        gp = config.gyro_params or GyroParams()
        models.gyro, models.gyro_rate_hz = Gyro(gp, rng_g), float(gp.rate_hz)
        models.notes["gyro"] = _params_dict(gp)
    if config.northstar:
        from ..sensors.northstar import Northstar, NorthstarParams

        # The room's ceiling is the world's; the rest of the model keeps its defaults.
        npar = config.northstar_params or NorthstarParams(ceiling_height_m=world.ceiling_height_m)
        projectors = [projector_from_spec(s) for s in world.projectors]
        models.northstar = Northstar(npar, projectors, rng_n)
        models.northstar_rate_hz = float(npar.rate_hz)
        models.notes["northstar"] = _params_dict(npar)
    if config.sonar:
        from ..sensors.sonar import SonarParams, SonarRing

        sp = config.sonar_params or SonarParams()
        models.sonar, models.sonar_rate_hz = SonarRing(sp, rng_s), float(sp.rate_hz)
        models.notes["sonar"] = _params_dict(sp)
    return models


def projector_from_spec(spec):
    """A :class:`indoorloc.sensors.northstar.Projector` for a :class:`~.world.ProjectorSpec`."""
    from ..sensors.northstar import Projector

    return Projector(room_id=spec.room, pose_xyt=(spec.x_m, spec.y_m, spec.yaw_rad))


def _params_dict(p) -> dict:
    if not is_dataclass(p):
        return {}
    return {k: _toml_value(v) for k, v in asdict(p).items() if _toml_value(v) is not None}


def _toml_value(v):
    if isinstance(v, bool | int | float | str):
        return v
    if isinstance(v, tuple | list) and all(isinstance(x, int | float) for x in v):
        return list(v)
    return None


def _edges_can_be_lost(encoder, robot: DiffDriveParams) -> bool:
    """Whether the robot can turn its encoders faster than they count.

    Only then are time stamps worth passing to the encoder model: with them it follows
    every single edge (~12 000 per wheel per second at 0.2 m/s on a P3-DX), without them
    it counts from the position, which is the same count when no edge is lost. The
    P3-DX at its 1.2 m/s top speed makes ~73 000 edges/s, below a 100 kHz encoder.
    """
    params = getattr(encoder, "params", None)
    if params is None or not hasattr(params, "max_count_rate_hz"):
        return False
    wheel_rev_s = robot.max_speed_m_s / (math.pi * robot.wheel_diameter_m)
    edges_per_s = wheel_rev_s * robot.gear_ratio * params.counts_per_rev
    return edges_per_s > params.max_count_rate_hz


def due_steps(k_first: int, k_last: int, rate_hz: float, physics_rate_hz: float) -> np.ndarray:
    """Physics steps in ``k_first..k_last`` at which a sensor of ``rate_hz`` samples.

    Step ``k`` is the instant ``k / physics_rate_hz``; a sensor samples at the first
    step at or after each of its own ticks ``j / rate_hz`` (step 0 included), so a
    10 Hz sensor on a 240 Hz physics clock samples every 24th step exactly.
    """
    if k_first == 0:
        return np.concatenate([[0], due_steps(1, k_last, rate_hz, physics_rate_hz)])
    n = k_last - k_first + 1
    period = _pattern_period(rate_hz, physics_rate_hz)
    if period is None:
        return k_first + _due_offsets.__wrapped__(k_first, n, rate_hz, physics_rate_hz)
    # The pattern repeats every `period` steps: cache it per phase (one control period
    # asks the same question over and over).
    return k_first + _due_offsets(k_first % period, n, rate_hz, physics_rate_hz)


@lru_cache(maxsize=64)
def _pattern_period(rate_hz: float, physics_rate_hz: float) -> int | None:
    """Steps after which the sampling pattern repeats: q of rate / physics = p / q.

    None when the ratio is no fraction with a small denominator (then every query is
    computed afresh).
    """
    ratio = rate_hz / physics_rate_hz
    frac = Fraction(ratio).limit_denominator(100_000)
    return frac.denominator if abs(float(frac) - ratio) < 1e-15 else None


@lru_cache(maxsize=4096)
def _due_offsets(phase: int, n: int, rate_hz: float, physics_rate_hz: float) -> np.ndarray:
    k = np.arange(phase, phase + n)
    ratio = rate_hz / physics_rate_hz
    # a step is due when it starts a new tick: floor(k r) > floor((k - 1) r)
    due = np.floor(k * ratio + 1e-9) > np.floor((k - 1) * ratio + 1e-9)
    out = np.flatnonzero(due)
    out.setflags(write=False)
    return out


Columns = dict[str, np.ndarray]
"""A chunk of readings: column name -> 1-D array, all of one length."""

TIME_EPS_S = 1e-9
"""Time stamps this close count as equal (they are sums of float steps)."""
LATEST_LOOKBACK = 8
"""Readings inspected by :meth:`SensorRig.latest` (more than any latency holds back)."""


class _Channel:
    """Truth samples waiting for one sensor model, and the readings already made.

    Readings stay numpy columns (pandas is too slow to touch every control period);
    a DataFrame is built only when the whole stream is asked for.
    """

    def __init__(self, name: str, measure: Callable[[dict], Columns | None]):
        self.name = name
        self.measure = measure
        self.pending: list[dict] = []
        self.done: list[Columns] = []
        self.n_rows = 0
        self.reported: dict[str, int] = {}

    def flush(self) -> None:
        if not self.pending:
            return
        batch = {k: np.concatenate([p[k] for p in self.pending]) for k in self.pending[0]}
        self.pending = []
        out = self.measure(batch)
        n = len(out["t"]) if out else 0
        if n:
            self.done.append(out)
            self.n_rows += n

    def frame(self) -> pd.DataFrame | None:
        self.flush()
        if not self.done:
            return None
        if len(self.done) > 1:
            self.done = [_join(self.done)]
        return pd.DataFrame(self.done[0])

    def tail(self, n: int) -> Columns | None:
        """The last ``n`` readings, touching only the newest chunks."""
        self.flush()
        if n <= 0 or not self.done:
            return None
        parts, have = [], 0
        for chunk in reversed(self.done):
            parts.append(chunk)
            have += len(chunk["t"])
            if have >= n:
                break
        joined = _join(parts[::-1])
        return {k: v[len(v) - min(n, len(v)) :] for k, v in joined.items()}


def _join(chunks: list[Columns]) -> Columns:
    if len(chunks) == 1:
        return chunks[0]
    return {k: np.concatenate([c[k] for c in chunks]) for k in chunks[0]}


class SensorRig:
    """Samples every fitted sensor from the truth an engine records, and builds the log.

    Parameters
    ----------
    models : SensorModels
        The sensor models (from :func:`build_sensor_models`, or stand-ins).
    config : RigConfig
        Rates and mounts.
    robot_nominal : DiffDriveParams
        What the robot's software believes; odometry.csv uses it (thesis Eq. 1-2).
    physics_rate_hz : float
        The engine's clock; every sample is stamped with the physics step it was taken at.
    ray_cast : callable, optional
        ``ray_cast(origins (K,2), directions (K,2), max_range_m) -> (K,)`` of the world.
    """

    def __init__(
        self,
        models: SensorModels,
        config: RigConfig,
        robot_nominal: DiffDriveParams,
        physics_rate_hz: float,
        ray_cast: Callable | None = None,
    ):
        self.models = models
        self.config = config
        self.robot_nominal = robot_nominal
        self.physics_rate_hz = float(physics_rate_hz)
        self.ray_cast = ray_cast
        self._last_ticks: tuple[float, int, int] | None = None
        self._encoder_edges_can_be_lost = _edges_can_be_lost(models.encoder_left, robot_nominal)
        self.rates_hz: dict[str, float] = {
            "ground_truth": config.ground_truth_rate_hz,
            "wheels": config.wheels_rate_hz,
        }
        self.channels: dict[str, _Channel] = {
            "ground_truth": _Channel("ground_truth", self._measure_truth),
            "wheels": _Channel("wheels", self._measure_wheels),
        }
        if models.gyro is not None:
            self.rates_hz["gyro"] = models.gyro_rate_hz
            self.channels["gyro"] = _Channel("gyro", self._measure_gyro)
        if models.northstar is not None:
            self.rates_hz["beacon"] = models.northstar_rate_hz
            self.channels["beacon"] = _Channel("beacon", self._measure_northstar)
        if models.sonar is not None:
            if ray_cast is None:
                raise ValueError("a sonar needs the world's ray_cast")
            self.rates_hz["sonar"] = models.sonar_rate_hz
            self.channels["sonar"] = _Channel("sonar", self._measure_sonar)
        for name, rate in self.rates_hz.items():
            if not 0 < rate <= self.physics_rate_hz:
                raise ValueError(
                    f"{name} rate {rate} Hz must be in (0, {self.physics_rate_hz}] Hz "
                    "(the physics rate)"
                )

    # ------------------------------------------------------------------ recording
    def needed(self, k: np.ndarray) -> np.ndarray:
        """Mask over consecutive physics steps ``k``: where any sensor samples."""
        mask = np.zeros(len(k), dtype=bool)
        k0, k1 = int(k[0]), int(k[-1])
        for name in self.channels:
            mask[due_steps(k0, k1, self.rates_hz[name], self.physics_rate_hz) - k0] = True
        return mask

    def record(self, k: np.ndarray, truth: np.ndarray) -> None:
        """Take the samples due among physics steps ``k`` (consecutive).

        ``truth`` has one row per step: x_m, y_m, theta_rad, yaw_rate_rad_s,
        wheel_angle_left_rad, wheel_angle_right_rad.
        """
        if len(k) == 0:
            return
        k0, k1 = int(k[0]), int(k[-1])
        for name, channel in self.channels.items():
            due = due_steps(k0, k1, self.rates_hz[name], self.physics_rate_hz) - k0
            if due.size:
                rows = truth[due]
                channel.pending.append({"t": (k[due]) / self.physics_rate_hz, "truth": rows})

    # ------------------------------------------------------------------ models
    def _measure_truth(self, b) -> Columns:
        s = b["truth"]
        return {"t": b["t"], "x": s[:, 0], "y": s[:, 1], "theta": s[:, 2]}

    def _measure_wheels(self, b) -> Columns:
        s = b["truth"]
        t = b["t"]
        t_enc = t if self._encoder_edges_can_be_lost else None
        tl = np.asarray(self.models.encoder_left.measure(s[:, 4], t_enc), dtype=np.int64)
        tr = np.asarray(self.models.encoder_right.measure(s[:, 5], t_enc), dtype=np.int64)
        # Odometry as the robot's firmware reports it: tick differences turned into
        # speeds with the NOMINAL wheel size and wheelbase (Eq. 1, 2, 5, 7).
        prev = self._last_ticks or (t[0], tl[0], tr[0])
        t_all = np.concatenate([[prev[0]], t])
        dt = np.diff(t_all)
        dl = np.diff(np.concatenate([[prev[1]], tl])) * self.robot_nominal.metres_per_tick
        dr = np.diff(np.concatenate([[prev[2]], tr])) * self.robot_nominal.metres_per_tick
        with np.errstate(invalid="ignore", divide="ignore"):
            v_l = np.where(dt > 0, dl / dt, 0.0)
            v_r = np.where(dt > 0, dr / dt, 0.0)
        self._last_ticks = (float(t[-1]), int(tl[-1]), int(tr[-1]))
        return {
            "t": t,
            "ticks_left": tl,
            "ticks_right": tr,
            "v": (v_l + v_r) / 2.0,
            "omega": (v_r - v_l) / self.robot_nominal.wheelbase_m,
        }

    def _measure_gyro(self, b) -> Columns:
        omega = self.models.gyro.measure(b["t"], b["truth"][:, 3])
        return {"t": b["t"], "omega_z": np.asarray(omega, dtype=float)}

    def _measure_northstar(self, b) -> Columns | None:
        pose = compose(b["truth"][:, :3], self.config.northstar_mount.as_array())
        return self.models.northstar.measure_columns(b["t"], pose)

    def _measure_sonar(self, b) -> Columns:
        pose = compose(b["truth"][:, :3], self.config.sonar_mount.as_array())
        ranges = np.array([self.models.sonar.measure(p, self.ray_cast) for p in pose])
        return {"t": b["t"], **{f"range_{i}": ranges[:, i] for i in range(ranges.shape[1])}}

    # ------------------------------------------------------------------ reading
    def _channel(self, stream: str) -> _Channel:
        src = "wheels" if stream == "odometry" else stream
        if src not in self.channels:
            raise KeyError(f"no sensor stream {stream!r}; fitted: {', '.join(self.channels)}")
        return self.channels[src]

    @staticmethod
    def _columns(stream: str, cols):
        """A stream's own columns (wheels and odometry share one channel)."""
        if stream == "wheels":
            return {k: cols[k] for k in ("t", "ticks_left", "ticks_right")}
        if stream == "odometry":
            return {k: cols[k] for k in ("t", "v", "omega")}
        return cols

    def readings(self, stream: str) -> pd.DataFrame | None:
        """Everything one stream has produced so far ("odometry" is part of "wheels")."""
        frame = self._channel(stream).frame()
        return None if frame is None else pd.DataFrame(self._columns(stream, frame))

    def latest(self, stream: str, now_s: float = math.inf) -> dict | None:
        """The newest reading of ``stream`` stamped no later than ``now_s``, as a dict.

        None before the first. A reading stamped in the future (the Northstar's frames
        carry its latency) is not out yet.
        """
        cols = self._channel(stream).tail(LATEST_LOOKBACK)
        if cols is None:
            return None
        i = int(np.searchsorted(cols["t"], now_s + TIME_EPS_S, side="right")) - 1
        if i < 0:
            return None
        return {k: v[i].item() for k, v in self._columns(stream, cols).items()}

    def new_messages(
        self, streams: tuple[str, ...] | None = None, now_s: float = math.inf
    ) -> list[Message]:
        """Readings stamped up to ``now_s`` not yet returned, as time-ordered messages.

        What an online estimator consumes (:meth:`indoorloc.logs.Log.messages` order:
        ties by the schema's stream order). Holding back readings stamped after
        ``now_s`` keeps the concatenation of successive calls in global time order.
        ``sonar`` messages carry ``range_0..7``.
        """
        order = [s for s in (*STREAMS, "sonar") if streams is None or s in streams]
        out = []
        for rank, stream in enumerate(order):
            src = "wheels" if stream == "odometry" else stream
            if src not in self.channels:
                continue
            channel = self.channels[src]
            channel.flush()
            done = channel.reported.get(stream, 0)
            new = channel.tail(channel.n_rows - done)
            if new is None:
                continue
            n_out = int(np.searchsorted(new["t"], now_s + TIME_EPS_S, side="right"))
            channel.reported[stream] = done + n_out
            cols = {k: v[:n_out] for k, v in self._columns(stream, new).items()}
            names = list(cols)
            for row in zip(*(cols[k].tolist() for k in names), strict=True):
                rec = dict(zip(names, row, strict=True))
                out.append((rec["t"], rank, Message(float(rec["t"]), stream, rec)))
        out.sort(key=lambda m: (m[0], m[1]))
        return [m[2] for m in out]

    # ------------------------------------------------------------------ log
    def to_log(self, meta_extra: dict | None = None) -> Log:
        """The log of everything recorded: wheels, odometry, gyro, beacon, ground truth."""
        streams = {}
        for name in ("wheels", "odometry", "gyro", "beacon", "ground_truth"):
            src = "wheels" if name == "odometry" else name
            if src in self.channels:
                frame = self.readings(name)
                if frame is not None and len(frame):
                    streams[name] = frame.reset_index(drop=True)
        sensors = {
            "wheels": {
                "model": "WheelEncoder",
                "rate_hz": self.rates_hz["wheels"],
                "mount": asdict(Mount()),
                **_prefix(self.models.notes.get("encoder", {})),
            }
        }
        if "gyro" in self.channels:
            sensors["gyro"] = {
                "model": "Gyro",
                "rate_hz": self.rates_hz["gyro"],
                "mount": asdict(self.config.gyro_mount),
                **_prefix(self.models.notes.get("gyro", {})),
                **gyro_noise(getattr(self.models.gyro, "params", None)),
            }
        if "beacon" in self.channels:
            sensors["beacon"] = {
                "model": "Northstar",
                "rate_hz": self.rates_hz["beacon"],
                "mount": asdict(self.config.northstar_mount),
                **_prefix(self.models.notes.get("northstar", {})),
            }
        if "sonar" in self.channels:
            sensors["sonar"] = {
                "model": "SonarRing",
                "rate_hz": self.rates_hz["sonar"],
                "mount": asdict(self.config.sonar_mount),
                "logged": False,
                "note": "sonar readings are online only: the log format has no sonar stream",
                **_prefix(self.models.notes.get("sonar", {})),
            }
        meta = {
            "format_version": FORMAT_VERSION,
            "robot": self.robot_nominal.to_dict(),
            "sensors": sensors,
            **(meta_extra or {}),
        }
        return Log(meta=meta, streams=streams)


def gyro_noise(params) -> dict:
    """``{"noise": {...}}``: a simulated gyro's noise in the keys of ``[sensors.NAME.noise]``
    (:data:`indoorloc.logs.sensors.SENSOR_KEYS`), which every estimator reads; empty for
    a stand-in model without :class:`~indoorloc.sensors.gyro.GyroParams`.

    The simulator knows its sensors exactly, so its logs say what they are: the white
    rate noise, the turn-on bias and its spread (Eq. 9), the scale error's spread and
    correlation time (Eq. 10-11). The wheels state none: their errors are the robot's
    (tyre sizes, slip on the physics engine's floor), not the encoders', and the
    filters estimate the wheels' scales. The Northstar's fixes carry their own
    variances (``var_*`` columns), which win over any stated noise.
    """
    from ..sensors.gyro import GyroParams

    if not isinstance(params, GyroParams):
        return {}
    return {
        "noise": {
            "noise_density_rad_s_rthz": params.noise_density_rad_s_rthz,
            "bias_rad_s": params.bias_rad_s,
            "bias_std_rad_s": params.bias_sigma_rad_s,
            "scale_std": params.scale_error_sigma,
            "scale_corr_time_s": params.scale_error_corr_time_s,
        }
    }


def _prefix(params: dict) -> dict:
    """Model parameters go under ``params`` so they never collide with the mount keys."""
    return {"params": params} if params else {}
