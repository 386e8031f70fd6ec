"""The thesis's speed-estimation rig (Sec. 4.5, Fig. 19), simulated.

A permanent-magnet DC motor on a variable supply, an incremental encoder of 512
pulses per revolution on its shaft (the thesis's 12.265625e-3 rad/pulse), a data
acquisition card that latches the pulse counter every 1 ms and time-stamps edges with
its 10 MHz counter clock, and an optical tachometer as the reference.

The motor (armature resistance R, inductance L, constant K for both back-emf and
torque, inertia J, viscous friction b, a constant load/Coulomb torque, and commutation
torque ripple)::

    L di/dt = V - R i - K w
    J dw/dt = K i (1 + r cos(n theta)) - b w - T_load tanh(w / w_s)
    dtheta/dt = w

is integrated with the classical fourth-order Runge-Kutta scheme at a fixed 20 kHz
(a step five times shorter than the electrical time constant L/R = 0.25 ms; the
encoder's edge times are interpolated between steps). The parameters that the thesis
does not give are fitted by :func:`fit_motor` to what it does give: 3 V -> 1620 rpm,
5 V -> 2866 rpm, and settling in about 0.5 s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..sensors.encoder import EncoderParams, IncrementalEncoder

__all__ = [
    "RIG_ENCODER",
    "RIG_MOTOR",
    "DaqCounter",
    "MotorParams",
    "RigParams",
    "RigRun",
    "TachometerParams",
    "fit_motor",
    "rpm_to_rad_s",
    "run_rig",
    "steady_speed_rad_s",
]

RPM = 2.0 * math.pi / 60.0
"""One rpm in rad/s."""


def rpm_to_rad_s(rpm):
    return np.asarray(rpm, dtype=float) * RPM


@dataclass(frozen=True)
class MotorParams:
    """A permanent-magnet DC motor with its load (SI units).

    The three mechanical values have no defaults: :func:`fit_motor` derives them from
    the thesis's speeds (``RIG_MOTOR``).
    """

    inertia_kg_m2: float
    """J of rotor, coupling and encoder disc (from the settling time)."""
    viscous_friction_nm_s_rad: float
    """b (from the speed-per-volt slope)."""
    load_torque_nm: float
    """Constant load plus Coulomb friction (from the speed offset at zero volts)."""
    resistance_ohm: float = 2.0
    """Armature resistance R (a small 6 V brushed motor)."""
    inductance_h: float = 0.5e-3
    """Armature inductance L; L/R = 0.25 ms, far faster than the mechanics."""
    torque_constant_nm_a: float = 0.0135
    """K, equal to the back-emf constant in V s/rad (SI); must be below 1/(speed per volt)."""
    ripple_fraction: float = 0.2
    """Commutation torque ripple r (peak, fraction of K i): 20 %, a three-slot motor."""
    ripple_per_rev: int = 6
    """Ripple periods n per revolution (three slots, two brushes: 6)."""
    coulomb_smoothing_rad_s: float = 1.0
    """w_s: the friction sign is smoothed over +/- 1 rad/s (keeps Runge-Kutta smooth)."""


def fit_motor(
    volts=(3.0, 5.0), rpm=(1620.0, 2866.0), settling_time_s: float = 0.5, **electrical
) -> MotorParams:
    """Choose b, load torque and J so the motor matches the thesis's rig.

    Steady state gives ``w = (K V - R T_load) / (K^2 + R b)``, a straight line in V:
    two (voltage, speed) points fix its slope ``a`` and offset ``c`` (``w = a V - c``),
    so ``b = (K / a - K^2) / R`` and ``T_load = c K / (a R)``. The mechanical time
    constant is ``tau = J R a / K``; the 2 % settling time ``tau ln 50`` is set to
    ``settling_time_s`` (the thesis's estimates converge in about 0.5 s).
    ``electrical`` overrides the other :class:`MotorParams` fields (R, L, K, ripple).
    """
    probe = MotorParams(0.0, 0.0, 0.0, **electrical)
    (v1, v2), (w1, w2) = volts, rpm_to_rad_s(rpm)
    a = (w2 - w1) / (v2 - v1)
    c = a * v1 - w1
    k, r = probe.torque_constant_nm_a, probe.resistance_ohm
    if not 0 < k < 1.0 / a:
        raise ValueError(f"torque constant {k} must be below 1/a = {1.0 / a:.4g} V s/rad")
    if c < 0:
        raise ValueError("the speeds imply a negative load torque")
    tau = settling_time_s / math.log(50.0)
    return replace(
        probe,
        inertia_kg_m2=float(tau * k / (r * a)),
        viscous_friction_nm_s_rad=float((k / a - k * k) / r),
        load_torque_nm=float(c * k / (a * r)),
    )


RIG_MOTOR = fit_motor()
"""The rig's motor: 3 V -> 1620 rpm, 5 V -> 2866 rpm, 2 % settling in 0.5 s."""


def steady_speed_rad_s(motor: MotorParams, voltage_v: float) -> float:
    """Mean steady speed at a supply voltage (ripple averages out; w >> w_s)."""
    k, r = motor.torque_constant_nm_a, motor.resistance_ohm
    w = (k * voltage_v - r * motor.load_torque_nm) / (k * k + r * motor.viscous_friction_nm_s_rad)
    return max(w, 0.0)


@dataclass(frozen=True)
class TachometerParams:
    """An external optical tachometer, the thesis's reference (Sec. 2.1.3, 4.4)."""

    gate_s: float = 0.1
    """It counts reflective-tape passes over a gate and shows the mean speed."""
    scale_error: float = 2e-4
    """Calibration error of this unit (0.02 %, inside a +/-0.05 % accuracy class)."""
    noise_fraction: float = 5e-5
    """Reading-to-reading noise, relative (0.005 %)."""
    resolution_rpm: float = 0.1
    """Display resolution."""


RIG_ENCODER = EncoderParams(
    lines_per_rev=512,
    quadrature_factor=1,
    edge_position_std_counts=0.01,
    eccentricity_rad=3e-4,
    max_count_rate_hz=100e3,
    capture_clock_hz=10e6,
)
"""The rig's encoder: 512 pulses/rev counted once per line, as in the thesis."""


@dataclass(frozen=True)
class RigParams:
    """Everything about the rig, in one place."""

    motor: MotorParams = RIG_MOTOR
    encoder: EncoderParams = RIG_ENCODER
    tachometer: TachometerParams = TachometerParams()
    sample_period_s: float = 1e-3
    """Base sampling period of the counter (thesis: 1 ms)."""
    sample_jitter_s: float = 35e-6
    """Std of the instants the PC actually latches the counter. The thesis's loop runs
    in software on a PC (PCI-1711 card), whose timer wanders by tens of microseconds;
    35 us is the one rig value we cannot know, chosen so that the classical method's
    error lands in the thesis's range (chapter "Speed from encoder pulses")."""
    sim_rate_hz: float = 20e3
    """Runge-Kutta step rate (>= 10 kHz)."""

    def __post_init__(self):
        for name in ("sample_period_s", "sim_rate_hz"):
            if not getattr(self, name) > 0:
                raise ValueError(f"RigParams.{name} must be positive")
        if self.sample_jitter_s < 0:
            raise ValueError("RigParams.sample_jitter_s must be >= 0")
        if self.sim_rate_hz < 10e3:
            raise ValueError("RigParams.sim_rate_hz must be at least 10 kHz")


class DaqCounter:
    """The card's pulse counter, latched by software at (jittered) sample instants.

    Calling it with the instants the program *believes* it samples at returns the
    counts it gets; the true instants scatter by ``jitter_s`` (normal, clipped at 4 std
    so the order of samples is kept).
    """

    def __init__(self, edge_times_s, edge_counts, start_count: int, jitter_s, rng):
        self._t = np.asarray(edge_times_s, float)
        self._c = np.asarray(edge_counts, np.int64)
        self._start = int(start_count)
        self.jitter_s = float(jitter_s)
        self._rng = rng

    def __call__(self, t_nominal_s) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t_nominal_s, float))
        j = np.clip(self._rng.standard_normal(t.size), -4.0, 4.0) * self.jitter_s
        i = np.searchsorted(self._t, t + j, side="right")
        return np.where(i > 0, self._c[np.maximum(i - 1, 0)], self._start)


@dataclass(frozen=True)
class RigRun:
    """One run of the rig at a constant supply voltage."""

    voltage_v: float
    params: RigParams
    t_s: np.ndarray
    """Simulation grid (s)."""
    omega_rad_s: np.ndarray
    """True shaft speed on the grid."""
    theta_rad: np.ndarray
    current_a: np.ndarray
    edge_times_s: np.ndarray
    """Captured edge time stamps (10 MHz ticks)."""
    edge_counts: np.ndarray
    start_count: int
    tach_gate_start_s: np.ndarray
    tach_rpm: np.ndarray
    """Tachometer reading of each gate."""
    seed: int

    @property
    def rad_per_count(self) -> float:
        return self.params.encoder.rad_per_count

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1])

    def counter(self) -> DaqCounter:
        """A fresh counter read-out (its jitter stream depends only on the run's seed)."""
        rng = np.random.default_rng([self.seed, 1])
        return DaqCounter(
            self.edge_times_s, self.edge_counts, self.start_count, self.params.sample_jitter_s, rng
        )

    def true_speed_at(self, t_s) -> np.ndarray:
        return np.interp(t_s, self.t_s, self.omega_rad_s)

    def tach_reference_at(self, t_s) -> np.ndarray:
        """The tachometer reading (rad/s) of the gate containing each time (NaN outside)."""
        t = np.asarray(t_s, float)
        gate = self.params.tachometer.gate_s
        k = np.floor((t - self.tach_gate_start_s[0]) / gate + 1e-9).astype(np.int64)
        ok = (k >= 0) & (k < self.tach_rpm.size)
        out = np.full(t.shape, np.nan)
        out[ok] = self.tach_rpm[k[ok]] * RPM
        return out


def _simulate_motor(m: MotorParams, voltage_v: float, n: int, dt: float, x0):
    """Fixed-step RK4 of (i, w, theta); a scalar loop (the ripple couples the states)."""
    R, L, K, J = m.resistance_ohm, m.inductance_h, m.torque_constant_nm_a, m.inertia_kg_m2
    b, tl, r, nr, ws = (
        m.viscous_friction_nm_s_rad,
        m.load_torque_nm,
        m.ripple_fraction,
        m.ripple_per_rev,
        m.coulomb_smoothing_rad_s,
    )
    cos, tanh = math.cos, math.tanh

    def f(i, w, th):
        di = (voltage_v - R * i - K * w) / L
        dw = (K * i * (1.0 + r * cos(nr * th)) - b * w - tl * tanh(w / ws)) / J
        return di, dw, w

    out = np.empty((n, 3))
    i, w, th = x0
    h2 = dt / 2.0
    for k in range(n):
        out[k] = i, w, th
        a1, b1, c1 = f(i, w, th)
        a2, b2, c2 = f(i + h2 * a1, w + h2 * b1, th + h2 * c1)
        a3, b3, c3 = f(i + h2 * a2, w + h2 * b2, th + h2 * c2)
        a4, b4, c4 = f(i + dt * a3, w + dt * b3, th + dt * c3)
        i += dt / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4)
        w += dt / 6.0 * (b1 + 2 * b2 + 2 * b3 + b4)
        th += dt / 6.0 * (c1 + 2 * c2 + 2 * c3 + c4)
    return out


def run_rig(
    voltage_v: float,
    duration_s: float,
    seed: int = 0,
    params: RigParams | None = None,
    from_rest: bool = True,
) -> RigRun:
    """Switch the supply to ``voltage_v`` at t = 0 and record for ``duration_s``.

    ``from_rest=False`` starts at the steady state instead (for sweeps over speed).
    The encoder's line errors are drawn from ``seed`` (one physical rig per seed).
    """
    p = params or RigParams()
    if not duration_s > 0:
        raise ValueError(f"duration_s must be positive, got {duration_s}")
    if voltage_v < 0:
        raise ValueError(f"voltage_v must be >= 0, got {voltage_v}")
    dt = 1.0 / p.sim_rate_hz
    n = round(duration_s / dt) + 1
    m = p.motor
    if from_rest:
        x0 = (0.0, 0.0, 0.0)
    else:
        w0 = steady_speed_rad_s(m, voltage_v)
        x0 = ((voltage_v - m.torque_constant_nm_a * w0) / m.resistance_ohm, w0, 0.0)
    x = _simulate_motor(m, float(voltage_v), n, dt, x0)
    t = np.arange(n) * dt
    rng = np.random.default_rng([seed, 0])
    enc = IncrementalEncoder(p.encoder, rng)
    start = int(enc.counts(x[:1, 2])[0])
    edge_t, edge_c = enc.edges(t, x[:, 2])

    tp = p.tachometer
    gates = np.arange(0.0, t[-1] - tp.gate_s + 1e-12, tp.gate_s)
    theta_at = np.interp(np.concatenate([gates, gates + tp.gate_s]), t, x[:, 2])
    mean_w = (theta_at[gates.size :] - theta_at[: gates.size]) / tp.gate_s
    trng = np.random.default_rng([seed, 2])
    reading = (
        mean_w / RPM * (1.0 + tp.scale_error + tp.noise_fraction * trng.standard_normal(gates.size))
    )
    reading = np.round(reading / tp.resolution_rpm) * tp.resolution_rpm
    return RigRun(
        voltage_v=float(voltage_v),
        params=p,
        t_s=t,
        omega_rad_s=x[:, 1],
        theta_rad=x[:, 2],
        current_a=x[:, 0],
        edge_times_s=edge_t,
        edge_counts=edge_c,
        start_count=start,
        tach_gate_start_s=gates,
        tach_rpm=reading,
        seed=int(seed),
    )
