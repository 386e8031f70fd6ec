"""The calibration procedures, run on the simulated lab (kinematic twin).

What a person does with the real robot, done on :class:`~indoorloc.simulation.kinematic.
KinematicLab` whose *true* robot differs from the nominal one:

- :func:`umbmark_runs`: the UMBmark squares (Borenstein & Feng 1996), 5 each way;
- :func:`protractor_turns`: the thesis's ten turns read off a protractor (Sec. 4.2);
- :func:`ruled_line`: straight runs over a measured line, for the distance scale
  (beyond the thesis: :mod:`indoorloc.calibration.distance`);
- :func:`gyro_at_rest` and :func:`gyro_turns`: the gyro standing still (Sec. 4.3) and
  turning through known angles, on the gyro model of :mod:`indoorloc.sensors.gyro`.

The robot follows a wheel program planned with the model it *believes* (nominal, or
calibrated): equal believed wheel travel on a leg, opposite travel for a believed turn
on the spot. What it believes it did is its odometry, computed afterwards from the
logged encoder ticks; the return error is the true end point minus that. Because the
error is measured against the robot's own odometry, small differences between the
planned and the driven program (speed ramps) do not enter it.

The kinematic twin has no slip. UMBmark's clusters have spread because of
non-systematic errors, so :class:`SlippingKinematicLab` adds them: each wheel's encoder
angle wanders from its ground travel with a variance proportional to the distance the
wheel rolls (the random part of wheel slip, :class:`SlipParams`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..estimators.odometry import odometry_from_ticks, wheel_travel_from_ticks
from ..robot import DiffDriveParams
from ..sensors.gyro import Gyro, GyroParams
from ..simulation.kinematic import KinematicLab
from ..simulation.sensors_rig import RigConfig
from ..simulation.world import umbmark_hall
from .umbmark import UMBMARK_RUNS_PER_DIRECTION, UMBMARK_SIDE_M

__all__ = [
    "RULED_LINE_M",
    "RULER_STD_M",
    "DriveParams",
    "SlipParams",
    "SlippingKinematicLab",
    "drive_square",
    "gyro_at_rest",
    "gyro_turns",
    "protractor_turns",
    "ruled_line",
    "umbmark_runs",
]


@dataclass(frozen=True)
class SlipParams:
    """Random wheel slip: the non-systematic odometry error of the simulated runs."""

    travel_std_m_sqrt_m: float = 1.0e-3
    """Std of one wheel's encoder-vs-ground travel difference after 1 m of rolling; it
    grows with the root of the distance. A stated choice (the thesis gives no figure):
    with it a 4 m square ends within about 5 cm (one sigma), as in UMBmark's plots."""


@dataclass(frozen=True)
class DriveParams:
    """How the calibration programs drive."""

    speed_m_s: float = 0.3
    """Speed on the legs (UMBmark's robots: a few tenths of a m/s)."""
    turn_rim_speed_m_s: float = 0.1
    """Wheel rim speed while turning on the spot (about 35 deg/s on a P3-DX)."""
    pause_s: float = 1.0
    """Standstill between legs and turns, so each starts from rest."""


class SlippingKinematicLab(KinematicLab):
    """The kinematic twin whose encoders also see random wheel slip (:class:`SlipParams`).

    The body moves exactly as the twin computes; the wheel angles the encoders read get
    an independent random walk per wheel, with variance ``(k^2 / r) |d angle|`` per step
    (``k`` the slip std per root metre, ``r`` the true radius), i.e. ``k^2`` per metre
    of rolling. Slip between wheel and floor is exactly such a difference between the
    turn of a wheel and its travel on the ground.
    """

    engine_name = "kinematic+slip"

    def __init__(self, *args, slip: SlipParams | None = None, **kwargs):
        self.slip = slip or SlipParams()
        super().__init__(*args, **kwargs)

    def _setup(self) -> None:
        super()._setup()
        # its own stream, so the sensor models' numbers do not change with the slip
        self._slip_rng = np.random.default_rng([self.seed, 0x511])
        self._slip_angle = np.zeros(2)

    def _advance(self, wheel_rate_targets: np.ndarray) -> np.ndarray:
        truth = super()._advance(wheel_rate_targets)
        d_angle = np.abs(np.asarray(wheel_rate_targets, dtype=float)) * self.dt_s
        k = self.slip.travel_std_m_sqrt_m
        steps = k * np.sqrt(d_angle / self._radii) * self._slip_rng.standard_normal(d_angle.shape)
        walk = self._slip_angle + np.cumsum(steps, axis=0)
        self._slip_angle = walk[-1].copy()
        truth[:, 4:6] += walk
        return truth


def _lab(robot_true, robot_nominal, seed, slip, engine: str = "kinematic"):
    rig = RigConfig(gyro=False, northstar=False, sonar=False)
    if engine == "kinematic":
        return SlippingKinematicLab(
            umbmark_hall(), robot_true, robot_nominal, rig, seed=seed, slip=slip
        )
    if engine == "pybullet":
        # tyres, caster and motor torque limits in a physics engine; its slip is its own
        from ..simulation.pybullet_lab import PyBulletLab

        return PyBulletLab(umbmark_hall(), robot_true, robot_nominal, rig, seed=seed)
    raise ValueError(f"engine must be 'kinematic' or 'pybullet', got {engine!r}")


def _commands(du_left_m: float, du_right_m: float, believed, nominal, rim_speed, rate_hz):
    """Wheel-speed commands (nominal rim speed, m/s) for a believed wheel travel.

    The firmware turns a command into a wheel rate with the nominal radius; the robot
    believes its wheel then rolled ``rate * believed radius``. Both wheels run for the
    same whole number of control periods, so a straight leg stays straight as believed.
    """
    scale_l = believed.left_diameter_m / nominal.wheel_diameter_m
    scale_r = believed.right_diameter_m / nominal.wheel_diameter_m
    n = max(1, math.ceil(max(abs(du_left_m), abs(du_right_m)) / (rim_speed / rate_hz)))
    duration = n / rate_hz
    return (
        np.full(n, du_left_m / duration / scale_l),
        np.full(n, du_right_m / duration / scale_r),
    )


def drive_square(
    sim, believed, clockwise: bool, side_m: float = UMBMARK_SIDE_M, drive: DriveParams | None = None
):
    """One UMBmark square on ``sim``, planned with the ``believed`` robot (module docstring)."""
    drive = drive or DriveParams()
    nominal = sim.robot_nominal
    rate = sim.control_rate_hz
    pause = round(drive.pause_s * rate)
    arc = math.pi / 2.0 * believed.wheelbase_m / 2.0
    sign = -1.0 if clockwise else 1.0
    for _ in range(4):
        sim.drive(*_commands(side_m, side_m, believed, nominal, drive.speed_m_s, rate))
        sim.step(0.0, 0.0, pause)
        sim.drive(
            *_commands(-sign * arc, sign * arc, believed, nominal, drive.turn_rim_speed_m_s, rate)
        )
        sim.step(0.0, 0.0, pause)


def _odometry_end(sim, believed: DiffDriveParams) -> np.ndarray:
    w = sim.readings("wheels")
    return odometry_from_ticks(w["ticks_left"], w["ticks_right"], believed)[-1]


def umbmark_runs(
    robot_true: DiffDriveParams,
    robot_nominal: DiffDriveParams,
    believed: DiffDriveParams | None = None,
    runs: int = UMBMARK_RUNS_PER_DIRECTION,
    side_m: float = UMBMARK_SIDE_M,
    seed: int = 0,
    slip: SlipParams | None = None,
    drive: DriveParams | None = None,
    engine: str = "kinematic",
) -> tuple[np.ndarray, np.ndarray]:
    """UMBmark return errors (m), clockwise and anticlockwise, shape (runs, 2) each.

    ``believed`` is the model the robot drives and dead-reckons with: the nominal robot
    before calibration, :func:`~.results.calibrated_robot` after. Run ``i`` uses seed
    ``seed + i`` (anticlockwise runs continue after the clockwise ones). ``engine``:
    ``"kinematic"`` (the twin with ``slip``) or ``"pybullet"`` (the physics engine on
    the flat hall; ``slip`` does not apply).
    """
    believed = believed or robot_nominal
    drive = drive or DriveParams()
    out = []
    for j, clockwise in enumerate((True, False)):
        errors = []
        for i in range(runs):
            with _lab(robot_true, robot_nominal, seed + j * runs + i, slip, engine) as sim:
                drive_square(sim, believed, clockwise, side_m, drive)
                errors.append(sim.pose[:2] - _odometry_end(sim, believed)[:2])
        out.append(np.array(errors))
    return out[0], out[1]


RULED_LINE_M = 3.0
"""Length of the measured line for the distance scale: the thesis's 3 m ruled y axis
(Sec. 4.9.1)."""
RULER_STD_M = 0.002
"""Reading error of a 3 m distance with a 1 m metal rule (three readings of ~1 mm)."""


def _wheel_travel_since(sim, w0, believed: DiffDriveParams):
    """Each wheel's travel (Eq. 1, the ``believed`` robot) since the wheel reading ``w0``."""
    w1 = sim.readings("wheels").iloc[-1]
    return wheel_travel_from_ticks(
        w1["ticks_left"] - w0["ticks_left"], w1["ticks_right"] - w0["ticks_right"], believed
    )


def protractor_turns(
    robot_true: DiffDriveParams,
    robot_nominal: DiffDriveParams,
    angles_rad,
    protractor_std_rad: float = math.radians(1.0),
    seed: int = 0,
    slip: SlipParams | None = None,
    drive: DriveParams | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The thesis's ten turns (Sec. 4.2): odometry (epsilon = 1) and protractor angles.

    The robot turns on the spot by each believed angle in ``angles_rad`` (signed, nominal
    model); the protractor reads the true heading change plus a Gaussian reading error.
    Returns ``(odometry_rad, protractor_rad)``.
    """
    drive = drive or DriveParams()
    rng = np.random.default_rng([seed, 0xA9])
    sim = _lab(robot_true, robot_nominal, seed, slip)
    rate = sim.control_rate_hz
    odo, true = [], []
    for angle in np.asarray(angles_rad, dtype=float):
        arc = angle * robot_nominal.wheelbase_m / 2.0
        w0 = sim.readings("wheels").iloc[-1]
        g0 = len(sim.readings("ground_truth"))
        sim.drive(
            *_commands(-arc, arc, robot_nominal, robot_nominal, drive.turn_rim_speed_m_s, rate)
        )
        sim.step(0.0, 0.0, round(drive.pause_s * rate))
        du_l, du_r = _wheel_travel_since(sim, w0, robot_nominal)
        odo.append(float(du_r - du_l) / robot_nominal.wheelbase_m)  # Eq. 2, unwrapped
        theta = np.unwrap(sim.readings("ground_truth")["theta"].to_numpy()[g0 - 1 :])
        true.append(theta[-1] - theta[0])
    true = np.array(true)
    return np.array(odo), true + rng.normal(0.0, protractor_std_rad, true.size)


def ruled_line(
    robot_true: DiffDriveParams,
    robot_nominal: DiffDriveParams,
    length_m: float = RULED_LINE_M,
    runs: int = 3,
    ruler_std_m: float = RULER_STD_M,
    seed: int = 0,
    slip: SlipParams | None = None,
    drive: DriveParams | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Straight runs of a believed ``length_m``: odometry and ruler distances (m).

    The robot drives forward what its nominal model says is ``length_m`` (equal wheel
    travel), ``runs`` times with a pause between; odometry is the mean wheel travel from
    the ticks (Eq. 1-2), the ruler reads the true displacement plus a Gaussian reading
    error of ``ruler_std_m`` (:data:`RULER_STD_M`). Returns
    ``(odometry_m, ruler_m)`` for :func:`~indoorloc.calibration.distance.distance_scale`.
    """
    if not length_m > 0 or runs < 1:
        raise ValueError(f"need length_m > 0 and runs >= 1, got {length_m}, {runs}")
    drive = drive or DriveParams()
    rng = np.random.default_rng([seed, 0x1E])
    sim = _lab(robot_true, robot_nominal, seed, slip)
    rate = sim.control_rate_hz
    odo, true = [], []
    for _ in range(runs):
        w0 = sim.readings("wheels").iloc[-1]
        g0 = sim.readings("ground_truth").iloc[-1]
        sim.drive(
            *_commands(length_m, length_m, robot_nominal, robot_nominal, drive.speed_m_s, rate)
        )
        sim.step(0.0, 0.0, round(drive.pause_s * rate))
        g1 = sim.readings("ground_truth").iloc[-1]
        du_l, du_r = _wheel_travel_since(sim, w0, robot_nominal)
        odo.append(0.5 * float(du_l + du_r))
        true.append(math.hypot(g1["x"] - g0["x"], g1["y"] - g0["y"]))
    true = np.array(true)
    return np.array(odo), true + rng.normal(0.0, ruler_std_m, true.size)


def gyro_at_rest(
    duration_s: float, params: GyroParams | None = None, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, float]:
    """A gyro standing still (Sec. 4.3): times, raw output (rad/s) and its true bias."""
    params = params or GyroParams()
    gyro = Gyro(params, np.random.default_rng(seed))
    t = np.arange(round(duration_s * params.rate_hz)) / params.rate_hz
    return t, gyro.measure(t, np.zeros_like(t)), gyro.true_bias_rad_s


def gyro_turns(
    angles_rad,
    rate_rad_s: float = math.radians(45.0),
    rest_s: float = 60.0,
    params: GyroParams | None = None,
    seed: int = 0,
) -> dict:
    """Stand still, then turn through known angles (Sec. 4.3), with the gyro model.

    Each turn accelerates to ``rate_rad_s`` in one second and back (a trapezoid through
    exactly the given angle), and is followed by two seconds at rest. Returns the rest
    record (``t_rest_s``, ``omega_rest``), per turn the raw integral, window length and
    angle, and the truth: ``true_bias_rad_s`` and ``true_scale`` (scale factor S plus
    the Gauss-Markov error B_s averaged over the turns).
    """
    params = params or GyroParams()
    gyro = Gyro(params, np.random.default_rng(seed))
    dt = 1.0 / params.rate_hz
    t_rest = np.arange(round(rest_s * params.rate_hz)) * dt
    omega_rest = gyro.measure(t_rest, np.zeros_like(t_rest))
    t_next = t_rest[-1] + dt
    integrals, durations, scales = [], [], []
    for angle in np.asarray(angles_rad, dtype=float):
        profile = _trapezoid(abs(angle), rate_rad_s, dt) * math.copysign(1.0, angle)
        profile = np.concatenate([profile, np.zeros(round(2.0 / dt))])
        t = t_next + np.arange(profile.size) * dt
        before = gyro.scale_error
        out = gyro.measure(t, profile)
        scales.append(params.scale_factor + 0.5 * (before + gyro.scale_error))
        integrals.append(float(out.sum() * dt))
        durations.append(profile.size * dt)
        t_next = t[-1] + dt
    return {
        "t_rest_s": t_rest,
        "omega_rest": omega_rest,
        "integral_rad": np.array(integrals),
        "duration_s": np.array(durations),
        "angle_rad": np.asarray(angles_rad, dtype=float),
        "true_bias_rad_s": gyro.true_bias_rad_s,
        "true_scale": float(np.mean(scales)),
    }


def _trapezoid(angle_rad: float, rate_rad_s: float, dt_s: float, ramp_s: float = 1.0):
    """Yaw rates per sample (held over dt) turning exactly ``angle_rad``: ramp, cruise, ramp."""
    n_ramp = round(ramp_s / dt_s)
    up = np.arange(1, n_ramp + 1) / n_ramp
    shape = np.concatenate([up, up[::-1]])
    # cruise samples at full rate, then scale the whole profile to the exact angle
    n_cruise = max(0, round((angle_rad / rate_rad_s - shape.sum() * dt_s) / dt_s))
    profile = np.concatenate([up, np.ones(n_cruise), up[::-1]])
    return profile * angle_rad / (profile.sum() * dt_s)
