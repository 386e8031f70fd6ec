"""A particle filter for global localization and the kidnapped robot (thesis Sec. 2.1.1).

The thesis names three problems: tracking from a known start (which its methods and
the EKF solve), *global localization* (no prior at all) and the *kidnapped robot*
(carried elsewhere without the encoders noticing), "the hardest of the three". A
Kalman filter holds one Gaussian and cannot represent "anywhere on the floor"; a
particle filter can. This one is augmented Monte Carlo localization (Thrun, Burgard
and Fox 2005, Table 8.3):

* particles (x, y, theta) start uniform over the floor when no prior is given;
* motion: the wheels' travel from the motion input every estimator shares
  (:class:`~indoorloc.fusion.motion_input.MotionInput`) and the gyro's (bias-corrected)
  turn, corrected by the log's ``[calibration]`` table as the EKF corrects them,
  accumulated in plain floats between measurements and applied to all particles at
  once with noise of the accumulated variance (one draw per measurement, not per 50 Hz
  sample);
* weights: beacon fixes (position and heading, noise from
  :class:`~indoorloc.fusion.ekf.BeaconNoise`, heading-flip hypotheses as a mixture)
  and landmark range/bearing, each mixed with a small uniform outlier density so that
  a spurious reading cannot wipe the particle set out;
* low-variance resampling at every beacon fix, and otherwise when the effective sample
  size drops below half;
* recovery: short- and long-term averages of the measurement likelihood (w_fast,
  w_slow); when the short one falls below the long one, a fraction
  max(0, 1 - w_fast / w_slow) of the particles is replaced by fresh ones drawn from the
  latest beacon fix (sensor resetting) or, without one, uniformly over the floor; every
  fix also seeds a small share of particles (a mixture proposal), which is what finds
  the pose from a uniform start, where no prior particle lies near the truth.

The per-particle loops (the motion, the landmark likelihood, the weights, the weighted
mean and covariance, the resampler's search) are compiled with numba: on 2000
particles numpy spent more on its calls than on the arithmetic. Every random number
is still drawn from the filter's numpy generator, in the same order, so a seed gives
the same draws; but numba's sin, cos, exp and atan2 (the C library's) may differ from
numpy's vectorised ones in the last place, and its sums run in another order, so the
estimate is not numpy's to the bit. The tests hold each kernel to its numpy formula
(1e-12) and the filter's accuracy over seeds to that of the numpy formulas.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from ..geometry import wrap_angle
from ..logs.sensors import sensor_mount
from .base import MOTION, Estimator, register_method
from .ekf import BeaconNoise, EKFParams, _calibration, _landmark_map, _wrap, motion_input
from .ekf.kernels import angle_mean
from .noise import beacon_variances, landmark_variances, resolve

__all__ = ["PFParams", "ParticleFilter", "low_variance_resample"]


@dataclass(frozen=True)
class PFParams:
    """Every tunable of :class:`ParticleFilter`, with units and reasons."""

    n_particles: int = 2000
    """Enough to cover a 4 m x 4 m floor at a beacon fix's few-cm spread after resampling."""
    floor_min_m: tuple[float, float] = (-0.5, -0.5)
    """Floor the uniform particles are drawn on (thesis lab, Sec. 4.9.3)."""
    floor_max_m: tuple[float, float] = (3.5, 3.5)
    uniform_start: bool = True
    """Ignore the start pose: global localization (thesis Sec. 2.1.1)."""
    motion: EKFParams = field(default_factory=EKFParams)
    """Motion noise per metre / second, as the EKF's."""
    motion_inflation: float = 4.0
    """Variance factor on the motion noise: keeps the particle cloud from collapsing."""
    gyro_bias_rad_s: float = math.radians(0.3)
    """Subtracted from the gyro when the log's ``[calibration]`` gives no bias: the
    thesis's constant (Sec. 4.3)."""
    beacon: BeaconNoise = field(default_factory=BeaconNoise)
    flip_prob: float = 0.2
    """Weight of the reflected heading in the beacon's heading mixture (Sec. 4.7.2)."""
    flip_axis_rad: float = 0.0
    """Reflection axis of a flipped heading: Northstar negates theta in its room frame."""
    outlier_prob: float = 0.05
    """Share of the uniform outlier density in every likelihood."""
    landmark_range_std_m: float = 0.05
    landmark_range_rel: float = 0.02
    landmark_bearing_std_rad: float = math.radians(2.0)
    alpha_slow: float = 0.01
    """Long-term likelihood average's rate (Thrun Table 8.3: alpha_slow << alpha_fast)."""
    alpha_fast: float = 0.2
    inject_below: float = 0.5
    """Inject only once the short-term likelihood falls below this share of the long-term
    one: 1 - w_fast / (inject_below w_slow). Thrun's rule is inject_below = 1; a margin
    keeps ordinary fluctuations from sprinkling fresh particles at every fix."""
    fix_mix_frac: float = 0.02
    """Share of particles drawn from each beacon fix at every resampling (a mixture
    proposal, Thrun et al. 2005 Sec. 8.3.5; sensor resetting, Lenser and Veloso 2000):
    a fix pins a pose that the prior particles may all have missed."""
    max_inject_frac: float = 0.5
    """Never replace more than this share of particles in one step."""
    resample_ess_frac: float = 0.5
    seed: int = 0
    """Seed of the filter's own generator: same log, same seed, same estimate."""


def low_variance_resample(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Indices drawn by the low-variance (systematic) sampler (Thrun et al. Table 4.4)."""
    return _systematic(weights, rng.random())


@njit(cache=True)
def _wrap_near(a):
    """``a`` wrapped to [-pi, pi): as it is when it lies there already (the usual case
    here: a heading plus a small turn, a difference of two wrapped angles), else by the
    floor modulo of :func:`~indoorloc.geometry.wrap_angle`."""
    if -math.pi <= a < math.pi:
        return a
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@njit(cache=True)
def _systematic(weights, u0):
    """Particle i is drawn for each pointer (u0 + k) / n in its slice of the cumulative
    weights (the first i whose cumulative weight reaches it; the last cumulative weight
    taken as one, against round-off below it)."""
    n = weights.shape[0]
    idx = np.empty(n, dtype=np.int64)
    i, c = 0, weights[0]
    for k in range(n):
        u = (u0 + k) / n
        while c < u and i < n - 1:
            i += 1
            c += weights[i]
        idx[k] = i
    return idx


@njit(cache=True)
def _move(x, dx, dy, dth, g, std):
    """Each particle (rows of ``x``: x, y, theta) moved in place by the body-frame motion
    (dx, dy, dth) plus its own noise ``g`` (standard normals, (n, 3)) times ``std``."""
    for i in range(x.shape[0]):
        bx, by, bth = dx + g[i, 0] * std[0], dy + g[i, 1] * std[1], dth + g[i, 2] * std[2]
        c, s = math.cos(x[i, 2]), math.sin(x[i, 2])
        x[i, 0] += c * bx - s * by
        x[i, 1] += s * bx + c * by
        x[i, 2] = _wrap_near(x[i, 2] + bth)


@njit(cache=True)
def _landmark_likelihood(x, mount, lx, ly, zr, zb, sr, sb, outlier, density):
    """p(range ``zr``, bearing ``zb`` | particle) for a landmark at (lx, ly) seen by the
    sensor at ``mount`` on each particle: Gaussian in range and wrapped bearing (stds
    ``sr``, ``sb``), mixed with share ``outlier`` of a uniform ``density``."""
    mx, my, mt = mount[0], mount[1], mount[2]
    norm = 1.0 / (2.0 * math.pi * sr * sb)
    lik = np.empty(x.shape[0])
    for i in range(x.shape[0]):
        c, s = math.cos(x[i, 2]), math.sin(x[i, 2])
        dx = lx - (x[i, 0] + c * mx - s * my)
        dy = ly - (x[i, 1] + s * mx + c * my)
        er = (zr - math.hypot(dx, dy)) / sr
        eb = _wrap_near(zb - (math.atan2(dy, dx) - (x[i, 2] + mt))) / sb
        lik[i] = (1.0 - outlier) * math.exp(-0.5 * er * er - 0.5 * eb * eb) * norm
        lik[i] += outlier * density
    return lik


@njit(cache=True)
def _reweigh(weights, lik):
    """Weights times the likelihood, normalised in place (uniform if all vanish):
    returns the likelihood of the measurement, sum_i w_i p(z | x_i), and the effective
    sample size 1 / sum_i w_i^2 of the new weights."""
    n = weights.shape[0]
    total = 0.0
    for i in range(n):
        weights[i] *= lik[i]
        total += weights[i]
    sq = 0.0
    for i in range(n):
        weights[i] = weights[i] / total if total > 0.0 else 1.0 / n
        sq += weights[i] * weights[i]
    return total, 1.0 / sq


@njit(cache=True)
def _mean_cov(x, w):
    """Weighted mean of the particles (circular in theta) and their weighted covariance
    about it (theta differences wrapped)."""
    mean, cov = np.zeros(3), np.zeros((3, 3))
    for i in range(x.shape[0]):
        mean[0] += w[i] * x[i, 0]
        mean[1] += w[i] * x[i, 1]
    mean[2] = angle_mean(w, x[:, 2])
    e = np.empty(3)
    for i in range(x.shape[0]):
        e[0], e[1] = x[i, 0] - mean[0], x[i, 1] - mean[1]
        e[2] = _wrap_near(x[i, 2] - mean[2])
        for r in range(3):
            for c in range(r, 3):
                cov[r, c] += w[i] * e[r] * e[c]
    for r in range(3):
        for c in range(r):
            cov[r, c] = cov[c, r]
    return mean, cov


@register_method("pf")
class ParticleFilter(Estimator):
    """Augmented MCL on (x, y, theta); see the module docstring.

    Parameters
    ----------
    params : PFParams
    landmarks : mapping id -> (x_m, y_m) or DataFrame (landmark_id, x, y)
    """

    stream_order = ("odometry", "wheels", "gyro", "beacon", "landmark_obs")
    requires_streams = (MOTION,)
    uses_landmark_map = True

    def __init__(self, robot=None, meta=None, params: PFParams | None = None, landmarks=None):
        super().__init__(robot, meta)
        self.params = resolve(self.meta, params or PFParams())  # the log's stated noise wins
        self.landmarks = _landmark_map(landmarks)
        self.beacon_mount = sensor_mount(self.meta, "beacon")
        self.landmark_mount = sensor_mount(self.meta, "landmark_obs")
        self.calibration = _calibration(self.meta, self.robot)
        if "gyro_bias_rad_s" not in (self.meta or {}).get("calibration", {}):
            self.calibration["gyro_bias_rad_s"] = self.params.gyro_bias_rad_s

    def start(self, t_s: float, pose0, cov0=None) -> None:
        p = self.params
        self.rng = np.random.default_rng(p.seed)
        n = p.n_particles
        if p.uniform_start and cov0 is None:
            self.particles = self._uniform(n)
        else:
            cov = np.diag([0.02**2, 0.02**2, math.radians(1.0) ** 2]) if cov0 is None else cov0
            self.particles = self.rng.multivariate_normal(np.asarray(pose0, float), cov, n)
            self.particles[:, 2] = wrap_angle(self.particles[:, 2])
        self.weights = np.full(n, 1.0 / n)
        self.t_s = float(t_s)
        self.motion = motion_input(self, p.motion)
        self.motion.reset(self.t_s)
        self._w_gyro: float | None = None
        self._t_gyro = -math.inf
        self._pending = [0.0, 0.0, 0.0]  # body-frame motion since the last flush
        self._pending_var = [0.0, 0.0, 0.0]  # along, across, heading
        self.w_slow = self.w_fast = 0.0
        self.injected = 0
        self._summary()

    def _uniform(self, n: int) -> np.ndarray:
        lo, hi = self.params.floor_min_m, self.params.floor_max_m
        return np.column_stack(
            [
                self.rng.uniform(lo[0], hi[0], n),
                self.rng.uniform(lo[1], hi[1], n),
                self.rng.uniform(-math.pi, math.pi, n),
            ]
        )

    # --- estimate ---------------------------------------------------------------------
    def _summary(self) -> None:
        self._mean, self._cov = _mean_cov(self.particles, self.weights)

    def _pose_now(self) -> tuple[float, float, float]:
        mx, my, mth = self._mean.tolist()
        dx, dy, dth = self._pending
        c, s = math.cos(mth), math.sin(mth)
        return mx + c * dx - s * dy, my + s * dx + c * dy, _wrap(mth + dth)

    @property
    def pose(self) -> np.ndarray:
        """Weighted mean of the particles moved by the motion not yet applied to them."""
        return np.array(self._pose_now())

    @property
    def cov(self) -> np.ndarray:
        return self._cov + np.diag(self._pending_var)  # pending noise, roughly axis-aligned

    def estimate_row(self) -> tuple[float, ...]:
        (a, b, c), (_, d, e), (_, _, f) = self._cov.tolist()
        va, vl, vt = self._pending_var  # cov's diagonal, in floats
        return (*self._pose_now(), a + va, b, c, d + vl, e, f + vt)

    # --- motion -------------------------------------------------------------------------
    def on_odometry(self, t_s: float, d: dict):
        if self.motion.odometry(t_s, d) is None:
            return False
        self._advance(t_s)

    def on_wheels(self, t_s: float, d: dict):
        if self.motion.wheels(t_s, d) is None:
            return False
        self._advance(t_s)

    def on_gyro(self, t_s: float, d: dict):
        self._advance(t_s)
        self._w_gyro, self._t_gyro = float(d["omega_z"]), t_s

    def _advance(self, t_s: float) -> None:
        """Accumulate the held motion since the last call (floats; particles untouched)."""
        step = self.motion.step(t_s)
        if step is None:
            return
        dt, dP, w_wheels, _, still = step
        p, q = self.params, self.params.motion
        if still:
            dth, q_th = 0.0, 0.0
        elif self._w_gyro is not None and t_s - self._t_gyro <= q.gyro_timeout_s:
            cal = self.calibration
            rate = self._w_gyro / cal["gyro_scale"] - cal["gyro_bias_rad_s"]
            dth = rate * dt
            q_th = (q.gyro_rate_var_rad2_s + q.gyro_scale_var_per_rad * abs(rate)) * dt
        else:
            dth = w_wheels * dt
            q_th = (
                q.wheel_heading_var_rad2_per_m * abs(dP)
                + (q.wheel_heading_var_rad2_per_rad * abs(dth))
                + q.wheel_heading_var_rad2_per_s * dt
            )
        px, py, pth = self._pending
        m = pth + 0.5 * dth
        self._pending = [px + dP * math.cos(m), py + dP * math.sin(m), pth + dth]
        k = p.motion_inflation
        va, vl, vt = self._pending_var
        self._pending_var = [
            va
            + k * (q.travel_var_m2_per_m * abs(dP) + (q.travel_var_m2_per_s * dt if dP else 0.0)),
            vl + k * q.lateral_var_m2_per_m * abs(dP),
            vt + k * q_th,
        ]

    def _flush(self) -> None:
        """Apply the accumulated motion to every particle, with its noise."""
        dx, dy, dth = self._pending
        va, vl, vt = self._pending_var
        if dx == dy == dth == va == vl == vt == 0.0:
            return
        g = self.rng.normal(size=(len(self.particles), 3))
        _move(self.particles, dx, dy, dth, g, np.sqrt([va, vl, vt]))
        self._pending = [0.0, 0.0, 0.0]
        self._pending_var = [0.0, 0.0, 0.0]

    # --- measurements --------------------------------------------------------------------
    def _sensor(self, mount):
        mx, my, mt = mount
        x = self.particles
        c, s = np.cos(x[:, 2]), np.sin(x[:, 2])
        return x[:, 0] + c * mx - s * my, x[:, 1] + s * mx + c * my, x[:, 2] + mt

    def on_beacon(self, t_s: float, d: dict):
        self._advance(t_s)
        if self.motion.stale:  # the pose is not predicted to the fix's time
            return False
        self._flush()
        p = self.params
        zx, zy, zt = float(d["x"]), float(d["y"]), float(d["theta"])
        sx, sy, st = self._sensor(self.beacon_mount)
        vx, vy, vth = beacon_variances(p.beacon, sx, sy, d)
        vxy = 0.5 * (vx + vy)
        lik_xy = np.exp(-0.5 * ((zx - sx) ** 2 + (zy - sy) ** 2) / vxy) / (2 * math.pi * vxy)
        norm_th = 1.0 / np.sqrt(2 * math.pi * vth)
        r0 = wrap_angle(zt - st)
        r1 = wrap_angle(2.0 * p.flip_axis_rad - zt - st)
        lik_th = norm_th * (
            (1 - p.flip_prob) * np.exp(-0.5 * r0**2 / vth)
            + p.flip_prob * np.exp(-0.5 * r1**2 / vth)
        )
        area = np.prod(np.subtract(p.floor_max_m, p.floor_min_m))
        lik = (1 - p.outlier_prob) * lik_xy * lik_th + p.outlier_prob / (area * 2 * math.pi)
        self._weigh(
            lik,
            fix=("beacon", zx, zy, zt, float(np.sqrt(np.min(vxy))), float(np.sqrt(np.min(vth)))),
        )

    def on_landmark_obs(self, t_s: float, d: dict):
        lm = self.landmarks.get(int(d["landmark_id"]))
        if lm is None:
            return False
        self._advance(t_s)
        if self.motion.stale:
            return False
        self._flush()
        p = self.params
        zr, zb = float(d["range"]), float(d["bearing"])
        var_r, var_b = landmark_variances(p, zr)
        sr, sb = math.sqrt(var_r), math.sqrt(var_b)
        # outlier density: any range up to the floor's diagonal, any bearing
        diag = math.hypot(*np.subtract(p.floor_max_m, p.floor_min_m))
        lik = _landmark_likelihood(
            self.particles, np.asarray(self.landmark_mount, dtype=float), lm[0], lm[1],
            zr, zb, sr, sb, p.outlier_prob, 1.0 / (diag * 2 * math.pi),
        )  # fmt: skip
        self._weigh(lik, fix=("landmark", lm[0], lm[1], zr, zb, sr, sb))

    def _weigh(self, lik: np.ndarray, fix) -> None:
        p = self.params
        w_avg, ess = _reweigh(self.weights, lik)  # w_avg: the measurement's likelihood
        if self.w_slow == 0.0:
            self.w_slow = self.w_fast = w_avg
        else:
            self.w_slow += p.alpha_slow * (w_avg - self.w_slow)
            self.w_fast += p.alpha_fast * (w_avg - self.w_fast)
        ratio = self.w_fast / (p.inject_below * self.w_slow)
        inject = min(p.max_inject_frac, max(0.0, 1.0 - ratio))
        beacon = fix is not None and fix[0] == "beacon"
        if ess < p.resample_ess_frac * len(lik) or inject > 0.0 or beacon:
            self._resample(inject, fix)
        self._summary()

    def _resample(self, inject: float, fix) -> None:
        n = len(self.particles)
        idx = low_variance_resample(self.weights, self.rng)
        new = self.particles[idx]
        beacon = fix is not None and fix[0] == "beacon"
        frac = max(inject, self.params.fix_mix_frac) if beacon else inject
        frac = min(frac, self.params.max_inject_frac)
        k = int(self.rng.binomial(n, frac)) if frac > 0.0 else 0
        if k:
            new[self.rng.choice(n, k, replace=False)] = self._fresh(k, fix)
            self.injected += k
        self.particles = new
        self.weights = np.full(n, 1.0 / n)

    def _fresh(self, k: int, fix) -> np.ndarray:
        """New particles that explain the latest reading (or uniform, without one).

        A beacon fix gives the pose (either heading hypothesis). A landmark's range and
        bearing leave one degree of freedom: the sensor anywhere on the circle of that
        radius around the landmark, facing so that the landmark sits at that bearing.
        """
        if fix is None:
            return self._uniform(k)
        if fix[0] == "landmark":
            _, lx, ly, zr, zb, sr, sb = fix
            phi = self.rng.uniform(-math.pi, math.pi, k)
            r = zr + self.rng.normal(0.0, sr, k)
            sx, sy = lx - r * np.cos(phi), ly - r * np.sin(phi)
            st = phi - zb + self.rng.normal(0.0, sb, k)
            mx, my, mt = self.landmark_mount
            th = st - mt
            c, s = np.cos(th), np.sin(th)
            return np.column_stack([sx - (c * mx - s * my), sy - (s * mx + c * my), wrap_angle(th)])
        _, zx, zy, zt, sxy, sth = fix
        mx, my, mt = self.beacon_mount
        th = zt - mt + self.rng.normal(0.0, sth, k)
        flip = self.rng.random(k) < self.params.flip_prob
        th[flip] = 2.0 * self.params.flip_axis_rad - zt - mt + self.rng.normal(0.0, sth, flip.sum())
        c, s = np.cos(th), np.sin(th)
        x = zx - (c * mx - s * my) + self.rng.normal(0.0, sxy, k)
        y = zy - (s * mx + c * my) + self.rng.normal(0.0, sxy, k)
        return np.column_stack([x, y, wrap_angle(th)])
