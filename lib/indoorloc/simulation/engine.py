"""What both engines share: commands in, truth and sensor readings out, a log at the end.

The thesis's client sent wheel speed commands to the robot server and read back its
state and sensors (Sec. 3.2, Fig. 13-15); :class:`LabSimulator` plays the server. A
controller calls :meth:`~LabSimulator.step` with left/right wheel speeds once per control
period (100 ms, the P3-DX's cycle), reads :meth:`~LabSimulator.new_messages` or
:meth:`~LabSimulator.latest`, and decides the next command; :meth:`~LabSimulator.run`
is that loop for a controller function. The truth (:attr:`~LabSimulator.pose`) is there
for scoring and for open-loop, truth-driven scenarios; a real controller must not use it.

Commands are wheel *rim speeds as the robot believes them* (m/s, nominal wheel size):
the firmware turns them into wheel rates with the nominal radius, so a true wheel that is
larger than nominal rolls further than commanded, which is the systematic error that
calibration finds (thesis Sec. 2.1.2.1, UMBmark). Speeds are clipped to the robot's
limit and ramped at its acceleration limit, identically in both engines.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable

import numpy as np

from ..logs import Log, Message
from ..robot import PIONEER_3DX, DiffDriveParams
from .sensors_rig import RigConfig, SensorModels, SensorRig, build_sensor_models
from .world import LabWorld, thesis_lab

__all__ = ["Controller", "LabSimulator"]

Controller = Callable[["LabSimulator"], "tuple[float, float] | None"]
"""``controller(sim) -> (v_left_m_s, v_right_m_s)``, or None to end the run."""

PHYSICS_RATE_HZ = 240.0
"""PyBullet's default step (1/240 s); the kinematic twin uses the same clock."""
CONTROL_RATE_HZ = 10.0
"""The P3-DX's command and state cycle (100 ms)."""


class LabSimulator(ABC):
    """A simulated Pioneer 3-DX in the lab: the interface both engines implement.

    Parameters
    ----------
    world : LabWorld
        The room (default :func:`~.world.thesis_lab`).
    robot_true : DiffDriveParams
        The robot as it really is (wheel diameters, effective wheelbase).
    robot_nominal : DiffDriveParams
        The robot as its software believes it is: commands and odometry.csv use it,
        and it is what the log's ``meta.toml`` ``[robot]`` records.
    rig : RigConfig
        Sensors, rates and mounts.
    seed : int
        Seeds every random stream (one per sensor, spawned from it).
    start_pose : (3,)
        Start pose of the base frame (x_m, y_m, theta_rad), standard convention.
    sensors : SensorModels, optional
        Stand-in sensor models (tests); default: the library's, built from ``rig``.
    """

    engine_name = "base"

    def __init__(
        self,
        world: LabWorld | None = None,
        robot_true: DiffDriveParams | None = None,
        robot_nominal: DiffDriveParams | None = None,
        rig: RigConfig | None = None,
        seed: int = 0,
        start_pose=(0.0, 0.0, 0.0),
        sensors: SensorModels | None = None,
        physics_rate_hz: float = PHYSICS_RATE_HZ,
        control_rate_hz: float = CONTROL_RATE_HZ,
    ):
        self.world = world or thesis_lab()
        self.robot_nominal = robot_nominal or PIONEER_3DX
        self.robot_true = robot_true or self.robot_nominal
        self.rig_config = rig or RigConfig()
        self.seed = int(seed)
        self.start_pose = np.asarray(start_pose, dtype=float).reshape(3)
        self.physics_rate_hz = float(physics_rate_hz)
        self.control_rate_hz = float(control_rate_hz)
        steps = self.physics_rate_hz / self.control_rate_hz
        if abs(steps - round(steps)) > 1e-9 or steps < 1:
            raise ValueError(
                f"control rate {control_rate_hz} Hz must divide the physics rate "
                f"{physics_rate_hz} Hz"
            )
        self.steps_per_control = round(steps)
        self.dt_s = 1.0 / self.physics_rate_hz
        self._k = 0  # physics steps taken
        self._wheel_rate = np.zeros(2)  # current wheel-rate targets (rad/s), after ramping
        self.need: np.ndarray | None = None  # steps of the current batch a sensor samples
        self._setup()
        seq = np.random.SeedSequence(self.seed)
        models = sensors or build_sensor_models(self.rig_config, self.robot_true, self.world, seq)
        self.rig = SensorRig(
            models, self.rig_config, self.robot_nominal, self.physics_rate_hz, self._ray_cast
        )
        self._pose, state = self._initial_state()
        self.rig.record(np.array([0]), state[None, :])

    # ------------------------------------------------------------------ engine hooks
    @abstractmethod
    def _setup(self) -> None:
        """Build the scene and place the robot at :attr:`start_pose`."""

    @abstractmethod
    def _initial_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Pose (3,) and truth row (6,) at t = 0."""

    @abstractmethod
    def _advance(self, wheel_rate_targets: np.ndarray) -> np.ndarray:
        """Take one physics step per row of targets (N, 2) in rad/s; truth rows (N, 6).

        ``self.need`` (N,) marks the steps some sensor samples; an engine may leave the
        other rows NaN, except the last (the pose after the batch).
        """

    @abstractmethod
    def _ray_cast(self, origins, directions, max_range_m):
        """Distances (K,) from origins (K, 2) along unit directions (K, 2); max if no hit."""

    # ------------------------------------------------------------------ driving
    @property
    def t_s(self) -> float:
        return self._k * self.dt_s

    @property
    def pose(self) -> np.ndarray:
        """True pose of the base frame (x_m, y_m, theta_rad): for scoring, not for control."""
        return self._pose.copy()

    def step(self, v_left_m_s: float, v_right_m_s: float, n_periods: int = 1) -> None:
        """Hold wheel-speed commands for ``n_periods`` control periods."""
        self.drive(np.full(n_periods, v_left_m_s), np.full(n_periods, v_right_m_s))

    def drive(self, v_left_m_s, v_right_m_s) -> None:
        """Open loop: one command pair per control period, all at once.

        Equivalent to calling :meth:`step` once per element, but hands the whole batch
        to the engine (the kinematic twin integrates it in one vectorised pass).
        """
        vl = np.asarray(v_left_m_s, dtype=float).ravel()
        vr = np.asarray(v_right_m_s, dtype=float).ravel()
        if vl.shape != vr.shape:
            raise ValueError(f"left and right commands differ in length: {vl.size} vs {vr.size}")
        if not (np.isfinite(vl).all() and np.isfinite(vr).all()):
            raise ValueError("wheel speed commands must be finite")
        if vl.size == 0:
            return
        targets = self._ramp(np.column_stack([vl, vr]))
        k = np.arange(self._k + 1, self._k + 1 + len(targets))
        self.need = self.rig.needed(k)
        truth = self._advance(targets)
        self._k = int(k[-1])
        self._pose = truth[-1, :3].copy()
        self.rig.record(k, truth)

    def _ramp(self, commands_m_s: np.ndarray) -> np.ndarray:
        """Wheel-rate targets per physics step: clipped to the top speed, slew-limited.

        A per-wheel rim acceleration limit of ``max_accel_m_s2`` (ARIA's TransAccel);
        the firmware converts speed to wheel rate with the nominal radius.
        """
        r = self.robot_nominal.wheel_radius_m
        vmax = self.robot_nominal.max_speed_m_s
        target = np.clip(commands_m_s, -vmax, vmax) / r  # (C, 2) rad/s
        a_step = self.robot_nominal.max_accel_m_s2 / r * self.dt_s
        n = self.steps_per_control
        # The recurrence on the rate at the end of each period is scalar work per period;
        # within a period the ramp is closed-form, so the (C, n, 2) array is broadcast.
        start = np.empty_like(target)
        cur = self._wheel_rate.copy()
        span = a_step * n
        for i in range(len(target)):
            start[i] = cur
            cur = cur + np.clip(target[i] - cur, -span, span)
        self._wheel_rate = cur
        ks = a_step * np.arange(1, n + 1)[None, :, None]
        delta = (target - start)[:, None, :]
        out = start[:, None, :] + np.clip(delta, -ks, ks)
        return out.reshape(-1, 2)

    def run(self, controller: Controller, duration_s: float = math.inf) -> None:
        """Closed loop: ask ``controller(self)`` for commands every control period.

        Stops when the controller returns None or after ``duration_s`` simulated seconds.
        """
        n_max = math.inf if math.isinf(duration_s) else round(duration_s * self.control_rate_hz)
        n = 0
        while n < n_max:
            cmd = controller(self)
            if cmd is None:
                break
            self.step(float(cmd[0]), float(cmd[1]))
            n += 1

    # ------------------------------------------------------------------ reading
    def latest(self, stream: str) -> dict | None:
        """Newest reading of a sensor stream (wheels, odometry, gyro, beacon, sonar).

        Only readings whose time stamp has been reached: a Northstar frame stamped with
        the detector's latency appears that much later.
        """
        return self.rig.latest(stream, self.t_s)

    def readings(self, stream: str):
        """All readings of a stream so far (a DataFrame, or None)."""
        return self.rig.readings(stream)

    def new_messages(self, streams: tuple[str, ...] | None = None) -> list[Message]:
        """Sensor messages since the previous call, in time order (what estimators eat).

        Each message is released once the simulated clock reaches its time stamp.
        """
        return self.rig.new_messages(streams, self.t_s)

    def to_log(self, notes: dict | None = None) -> Log:
        """Everything so far as a :class:`~indoorloc.logs.Log`, with ground truth.

        ``meta.toml`` records the nominal robot under ``[robot]`` and the truth, the
        engine, the seed and the world under ``[source]``.
        """
        source = {
            "simulator": f"indoorloc.simulation ({self.engine_name})",
            "engine": self.engine_name,
            "seed": self.seed,
            "physics_rate_hz": self.physics_rate_hz,
            "control_rate_hz": self.control_rate_hz,
            "start_pose": [float(v) for v in self.start_pose],
            "robot_true": self.robot_true.to_dict(),
            "world": _world_summary(self.world),
            **(notes or {}),
        }
        return self.rig.to_log({"source": source})

    def close(self) -> None:  # noqa: B027 - most engines hold nothing to release
        """Release engine resources (PyBullet's physics server); idempotent."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _world_summary(world: LabWorld) -> dict:
    """What a reader of the log needs to know about the room (TOML-friendly)."""
    return {
        "floor_min_m": list(world.floor_min_m),
        "floor_size_m": list(world.floor_size_m),
        "ceiling_height_m": world.ceiling_height_m,
        "projectors": [
            {"x_m": p.x_m, "y_m": p.y_m, "yaw_rad": p.yaw_rad, "room": p.room}
            for p in world.projectors
        ],
        "bumps": [b.name for b in world.bumps],
        "patches": [p.name for p in world.patches],
        "obstacles": [b.name for b in world.obstacles],
    }
