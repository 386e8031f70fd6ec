"""Gyroscope calibration: bias at rest, how long to rest (Allan deviation), scale factor.

The thesis (Sec. 4.3) removes a constant bias, the mean of the gyro's output while the
robot stands still (about 0.3 deg/s on its gyro), and models the rest as Eq. 10-11:
``psi_dot = (S + B_s) Omega + B_rb + v``. Three questions follow:

- :func:`bias_from_stationary`: the bias and its standard error from one still stretch;
- :func:`allan_deviation` and :func:`fit_allan_noise`: the overlapping Allan deviation
  (IEEE Std 952-1997, Annex C) and the angle random walk ``N``, bias instability ``B``
  and rate random walk ``K`` read off it; :func:`stand_still_time` turns them into how
  long the robot must stand still for a bias of a given accuracy;
- :func:`scale_from_turns`: the scale factor from turns through known angles.

``allantools`` is not among the project's pinned dependencies; the overlapping Allan
variance is a few lines on a cumulative sum, checked in the tests against the
closed forms for white noise (``N / sqrt(tau)``) and random walk (``K sqrt(tau / 3)``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq, nnls

__all__ = [
    "AllanNoise",
    "BiasEstimate",
    "ScaleEstimate",
    "allan_deviation",
    "bias_from_stationary",
    "fit_allan_noise",
    "log_spaced_clusters",
    "scale_from_turns",
    "stand_still_time",
    "stationary_mask",
]

BIAS_INSTABILITY_FACTOR = math.sqrt(2.0 * math.log(2.0) / math.pi)
"""Flat floor of the Allan deviation per unit bias instability B (0.664, IEEE 952)."""


def _rate(omega_rad_s, what: str = "yaw rate") -> np.ndarray:
    w = np.asarray(omega_rad_s, dtype=float).ravel()
    if w.size < 2:
        raise ValueError(f"{what}: need at least two samples, got {w.size}")
    if not np.all(np.isfinite(w)):
        raise ValueError(f"{what}: samples must be finite")
    return w


@dataclass(frozen=True)
class BiasEstimate:
    """The bias of a gyro from a still stretch, rad/s."""

    bias_rad_s: float
    std_rad_s: float
    """Standard error of the mean assuming white noise, ``sigma / sqrt(n)``."""
    noise_std_rad_s: float
    """Sample-to-sample scatter (the rate noise at the logged rate)."""
    duration_s: float
    n: int


def bias_from_stationary(t_s, omega_rad_s) -> BiasEstimate:
    """The thesis's bias estimate: the mean of the gyro while the robot stands still.

    The standard error assumes white rate noise; the Allan deviation at ``tau`` equal
    to the stretch's length says whether slower noise makes it larger
    (:func:`stand_still_time`).
    """
    w = _rate(omega_rad_s)
    t = np.asarray(t_s, dtype=float).ravel()
    if t.shape != w.shape:
        raise ValueError(f"time and rate differ in length: {t.size} vs {w.size}")
    sd = float(w.std(ddof=1))
    return BiasEstimate(float(w.mean()), sd / math.sqrt(w.size), sd, float(t[-1] - t[0]), w.size)


def stationary_mask(t_s, t_motion_s, moving, margin_s: float = 0.5) -> np.ndarray:
    """Which time stamps ``t_s`` lie in still stretches of another stream.

    ``moving`` (bool, one per ``t_motion_s``) says where the wheels turn (encoder counts
    or odometry speed). A sample is still when no motion sample within ``margin_s`` of
    it is moving, so that the start and end of a motion (and the time-stamp offset
    between streams) are not counted as rest.
    """
    t = np.asarray(t_s, dtype=float).ravel()
    tm = np.asarray(t_motion_s, dtype=float).ravel()
    mv = np.asarray(moving, dtype=bool).ravel()
    if tm.shape != mv.shape:
        raise ValueError("t_motion_s and moving differ in length")
    if np.any(np.diff(tm) < 0):
        raise ValueError("t_motion_s must be non-decreasing")
    t_moving = tm[mv]
    inside = (t >= tm[0]) & (t <= tm[-1])
    if t_moving.size == 0:
        return inside
    # distance from each t to the nearest moving time
    j = np.searchsorted(t_moving, t)
    before = np.abs(t - t_moving[np.clip(j - 1, 0, t_moving.size - 1)])
    after = np.abs(t_moving[np.clip(j, 0, t_moving.size - 1)] - t)
    return inside & (np.minimum(before, after) > margin_s)


def log_spaced_clusters(n: int, per_decade: int = 10) -> np.ndarray:
    """Cluster sizes m (samples per average) for the Allan deviation, 1 .. n // 10.

    Beyond a tenth of the record an Allan deviation rests on fewer than ten independent
    clusters and scatters by more than a quarter of its value, so the default stops there.
    """
    if n < 20:
        raise ValueError(f"need at least 20 samples for an Allan deviation, got {n}")
    top = math.log10(n // 10)
    m = np.unique(np.round(np.logspace(0, top, max(2, round(top * per_decade) + 1))))
    return m.astype(int)


def allan_deviation(omega_rad_s, dt_s: float, m=None) -> tuple[np.ndarray, np.ndarray]:
    """Overlapping Allan deviation of a rate signal sampled every ``dt_s``.

    With the integrated angle ``theta_k = dt sum_{i<k} omega_i`` and ``tau = m dt``,
    ``sigma^2(tau) = sum_k (theta_{k+2m} - 2 theta_{k+m} + theta_k)^2 / (2 tau^2 (N - 2m))``
    (IEEE Std 952-1997, Eq. C.4 with overlapping clusters).

    Returns
    -------
    tau_s, adev_rad_s : ndarray
        Averaging times and Allan deviations (same unit as the input rate).
    """
    w = _rate(omega_rad_s)
    if dt_s <= 0:
        raise ValueError(f"dt_s must be positive, got {dt_s}")
    m = log_spaced_clusters(w.size) if m is None else np.asarray(m, dtype=int)
    if np.any(m < 1) or np.any(2 * m > w.size):
        raise ValueError(f"cluster sizes must lie in 1 .. {(w.size) // 2}")
    theta = np.concatenate([[0.0], np.cumsum(w)]) * dt_s
    n = theta.size
    avar = np.empty(m.size)
    for i, mi in enumerate(m):
        d = theta[2 * mi :] - 2.0 * theta[mi : n - mi] + theta[: n - 2 * mi]
        avar[i] = (d @ d) / (2.0 * (mi * dt_s) ** 2 * d.size)
    return m * dt_s, np.sqrt(avar)


@dataclass(frozen=True)
class AllanNoise:
    """Gyro noise terms read off an Allan deviation (IEEE Std 952-1997, Annex C).

    ``sigma^2(tau) = N^2 / tau + (0.664 B)^2 + K^2 tau / 3``.
    """

    arw_rad_s_sqrt_hz: float
    """Angle random walk N: white rate noise density, rad/s/sqrt(Hz) (= rad/sqrt(s))."""
    bias_instability_rad_s: float
    """Bias instability B, rad/s (the flat floor is 0.664 B)."""
    rrw_rad_s_sqrt_s: float
    """Rate random walk K, rad/s/sqrt(s)."""

    def adev(self, tau_s) -> np.ndarray:
        """Allan deviation this model predicts at ``tau_s``."""
        tau = np.asarray(tau_s, dtype=float)
        var = (
            self.arw_rad_s_sqrt_hz**2 / tau
            + (BIAS_INSTABILITY_FACTOR * self.bias_instability_rad_s) ** 2
            + self.rrw_rad_s_sqrt_s**2 * tau / 3.0
        )
        return np.sqrt(var)


def fit_allan_noise(tau_s, adev_rad_s, duration_s: float | None = None) -> AllanNoise:
    """Fit N, B and K to an Allan deviation by non-negative least squares on the variance.

    Each point is weighted by its uncertainty: the Allan variance at ``tau`` from a
    record ``duration_s`` long has a relative error of about ``sqrt(tau / duration_s)``
    (one over the root of the number of independent clusters). Without ``duration_s``
    all points count alike in relative terms.
    """
    tau = np.asarray(tau_s, dtype=float)
    var = np.asarray(adev_rad_s, dtype=float) ** 2
    if tau.shape != var.shape or tau.size < 3:
        raise ValueError("need at least three (tau, adev) points of equal length")
    weight = 1.0 / var
    if duration_s is not None:
        weight = weight * np.sqrt(duration_s / tau)
    design = np.column_stack([1.0 / tau, np.full_like(tau, BIAS_INSTABILITY_FACTOR**2), tau / 3.0])
    coef, _ = nnls(design * weight[:, None], var * weight)
    n2, b2, k2 = coef
    return AllanNoise(math.sqrt(n2), math.sqrt(b2), math.sqrt(k2))


def stand_still_time(accuracy_rad_s: float, noise: AllanNoise, max_s: float = 1e6) -> float:
    """How long to stand still so that the bias (a mean over that time) has a one-sigma
    error of ``accuracy_rad_s``.

    The mean over ``tau`` of a gyro at rest scatters by the Allan deviation at ``tau``
    (exactly so for white noise, where both are ``N / sqrt(tau)``). Returns the
    shortest such ``tau``; ``inf`` when the model's minimum lies above the accuracy
    (bias instability or rate random walk forbid it).
    """
    if accuracy_rad_s <= 0:
        raise ValueError("accuracy_rad_s must be positive")
    if noise.arw_rad_s_sqrt_hz == 0:
        return 0.0 if noise.adev(1.0) <= accuracy_rad_s else math.inf
    # below the minimum of sigma(tau) the curve falls monotonically
    k2 = noise.rrw_rad_s_sqrt_s**2
    tau_min = math.sqrt(3.0) * noise.arw_rad_s_sqrt_hz / math.sqrt(k2) if k2 > 0 else max_s
    tau_min = min(tau_min, max_s)
    if float(noise.adev(tau_min)) > accuracy_rad_s:
        return math.inf
    # N > 0, so sigma(tau) grows without bound as tau -> 0 and a root lies below tau_min
    lo = min(tau_min, (noise.arw_rad_s_sqrt_hz / accuracy_rad_s) ** 2) / 1e3
    return float(brentq(lambda x: float(noise.adev(x)) - accuracy_rad_s, lo, tau_min))


@dataclass(frozen=True)
class ScaleEstimate:
    """Gyro scale factor k (measured rate = k true rate + bias) with its uncertainty."""

    scale: float
    std: float
    n_turns: int


def scale_from_turns(integrated_rad, duration_s, reference_rad, bias_rad_s: float) -> ScaleEstimate:
    """Scale factor from turns through known angles (Eq. 10's ``S + B_s``).

    For each turn the bias-corrected integral of the gyro is ``I - b T = k Theta``;
    ``k`` is the least-squares slope through the origin. Turning both ways makes an
    error in ``b`` cancel to first order (it adds ``b T`` to both directions, while
    ``k Theta`` changes sign).

    Parameters
    ----------
    integrated_rad : array_like, shape (n,)
        Integral of the raw gyro output over each turn, rad.
    duration_s : array_like, shape (n,)
        Length of each turn's integration window.
    reference_rad : array_like, shape (n,)
        The known (reference) angle of each turn, signed.
    bias_rad_s : float
        Bias to remove (from :func:`bias_from_stationary`).
    """
    i = np.asarray(integrated_rad, dtype=float).ravel()
    t = np.asarray(duration_s, dtype=float).ravel()
    ref = np.asarray(reference_rad, dtype=float).ravel()
    if not (i.shape == t.shape == ref.shape) or i.size < 2:
        raise ValueError("need at least two turns, with as many durations and reference angles")
    y = i - bias_rad_s * t
    sxx = float(ref @ ref)
    if sxx == 0:
        raise ValueError("all reference angles are zero: nothing to scale")
    k = float(ref @ y) / sxx
    resid = y - k * ref
    std = math.sqrt(float(resid @ resid) / (i.size - 1) / sxx)
    return ScaleEstimate(k, std, i.size)
