"""Yaw-rate gyroscope: thesis Sec. 4.3, Eq. 9-11.

The thesis models the rate the gyro reports as (Eq. 10)

    psi_dot_gyro = (S + B_s) Omega + B_rb (1 - exp(-t / T)) + v(t)

with ``Omega`` the true yaw rate, ``S`` the nominal scale factor, ``B_rb`` a random
bias that is constant once the gyro is on (Eq. 9, ``dB_rb/dt = 0``), ``B_s`` a
scale-factor error that is a first-order Gauss-Markov process (Eq. 11,
``dB_s/dt = -B_s / T_s + w``) and ``v`` white noise. The output saturates at the
range of the part (+/-180 deg/s in the thesis).

Defaults: the thesis measured a stationary mean of about 0.3 deg/s that did not change
with time; the noise density is the ADXRS150's 0.05 deg/s/sqrt(Hz).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Gyro", "GyroParams"]


@dataclass(frozen=True)
class GyroParams:
    """Every parameter of the gyro model (Eq. 9-11), SI units."""

    rate_hz: float = 10.0
    """Output rate; the P3-DX server reports its gyro once per 100 ms packet cycle."""
    bias_rad_s: float = math.radians(0.3)
    """Mean turn-on bias: the thesis's stationary mean of about 0.3 deg/s (Sec. 4.3)."""
    bias_sigma_rad_s: float = math.radians(0.05)
    """Spread of the constant bias drawn at each power-on (Eq. 9); small: it was stable."""
    bias_warmup_s: float = 0.0
    """Time constant T of the bias's turn-on transient in Eq. 10; 0 = none (none was seen)."""
    scale_factor: float = 1.0
    """Nominal scale factor S of Eq. 10 (output already converted to rad/s)."""
    scale_error_sigma: float = 0.005
    """Stationary std of the Gauss-Markov scale-factor error B_s (0.5 %, thermal drift)."""
    scale_error_corr_time_s: float = 300.0
    """Correlation time T_s of B_s (Eq. 11): minutes, the time scale of the part's warming."""
    noise_density_rad_s_rthz: float = math.radians(0.05)
    """White rate-noise density of v(t) (ADXRS150: 0.05 deg/s/sqrt(Hz), facts.md)."""
    range_rad_s: float = math.radians(180.0)
    """Saturation: the output is clipped to +/- this (thesis: +/-180 deg/s)."""

    def __post_init__(self):
        for name in ("rate_hz", "scale_error_corr_time_s", "range_rad_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"GyroParams.{name} must be positive, got {getattr(self, name)}")
        for name in ("bias_sigma_rad_s", "bias_warmup_s", "scale_error_sigma"):
            if getattr(self, name) < 0:
                raise ValueError(f"GyroParams.{name} must be >= 0, got {getattr(self, name)}")
        if self.noise_density_rad_s_rthz < 0:
            raise ValueError("GyroParams.noise_density_rad_s_rthz must be >= 0")

    @property
    def noise_sigma_rad_s(self) -> float:
        """Std of v per sample at ``rate_hz``: density * sqrt(rate)."""
        return self.noise_density_rad_s_rthz * math.sqrt(self.rate_hz)


class Gyro:
    """A gyro that keeps its state between calls (Eq. 10-11).

    Parameters
    ----------
    params : GyroParams
    rng : numpy.random.Generator
        The constant bias and the initial scale-factor error are drawn from it at
        construction; two independent child streams (``rng.spawn``) then feed the
        Gauss-Markov process and the white noise, one number each per sample, so that
        calling :meth:`measure` once on a series or in chunks of any length gives the
        same numbers.
    """

    def __init__(self, params: GyroParams, rng: np.random.Generator):
        self.params = params
        self.true_bias_rad_s = float(params.bias_rad_s + params.bias_sigma_rad_s * rng.normal())
        """The constant random bias B_rb of this unit (Eq. 9); calibration aims at it."""
        self.scale_error = float(params.scale_error_sigma * rng.normal())
        """The current scale-factor error B_s; starts in its stationary distribution."""
        self._gm_rng, self._noise_rng = rng.spawn(2)
        self._t_last_s: float | None = None
        self._t_on_s: float | None = None

    def measure(self, t_s, yaw_rate_rad_s) -> np.ndarray:
        """Gyro output omega_z (rad/s) for true yaw rates at increasing times.

        Parameters
        ----------
        t_s : array (N,)
            Sample times, strictly increasing and later than those of earlier calls.
        yaw_rate_rad_s : array (N,)
            True yaw rate Omega at those times.

        Returns
        -------
        array (N,)
            ``clip((S + B_s) Omega + B_rb (1 - exp(-t/T)) + v, -range, range)``.
        """
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        omega = np.atleast_1d(np.asarray(yaw_rate_rad_s, dtype=float))
        if t.ndim != 1 or t.shape != omega.shape:
            raise ValueError(
                f"t_s and yaw_rate_rad_s must be 1-D of equal length, got {t.shape}, {omega.shape}"
            )
        if t.size == 0:
            return np.empty(0)
        if not np.all(np.isfinite(t)) or not np.all(np.isfinite(omega)):
            raise ValueError("t_s and yaw_rate_rad_s must be finite")
        prev = t[0] if self._t_last_s is None else self._t_last_s
        dt = np.diff(t, prepend=prev)
        if np.any(dt[1:] <= 0) or (self._t_last_s is not None and dt[0] <= 0):
            raise ValueError("gyro sample times must be strictly increasing across calls")
        if self._t_on_s is None:
            self._t_on_s = float(t[0])

        p = self.params
        phi = np.exp(-dt / p.scale_error_corr_time_s)
        q = p.scale_error_sigma * np.sqrt(1.0 - phi**2) * self._gm_rng.standard_normal(t.size)
        scale_error = _gauss_markov(self.scale_error, dt / p.scale_error_corr_time_s, q)
        self.scale_error = float(scale_error[-1])
        self._t_last_s = float(t[-1])

        bias = self.true_bias_rad_s
        if p.bias_warmup_s > 0:
            bias = bias * -np.expm1(-(t - self._t_on_s) / p.bias_warmup_s)
        noise = p.noise_sigma_rad_s * self._noise_rng.standard_normal(t.size)
        out = (p.scale_factor + scale_error) * omega + bias + noise
        return np.clip(out, -p.range_rad_s, p.range_rad_s)


def _gauss_markov(x0: float, dtau, q) -> np.ndarray:
    """Run ``x_j = exp(-dtau_j) x_{j-1} + q_j`` from ``x0`` without a Python loop.

    With ``a_j = exp(tau_j)`` (``tau`` the cumulative ``dtau``), ``x_j a_j`` is the
    running sum ``x0 + sum(q a)``. ``a`` grows without bound, so the series is cut into
    blocks spanning at most 50 correlation times (``e^50`` is far from overflow).
    """
    out = np.empty(len(q))
    tau = np.cumsum(dtau)
    start = 0
    while start < len(q):
        base = tau[start - 1] if start else 0.0
        stop = int(np.searchsorted(tau, base + 50.0, side="right"))
        stop = max(stop, start + 1)
        a = np.exp(tau[start:stop] - base)
        out[start:stop] = (x0 + np.cumsum(q[start:stop] * a)) / a
        x0 = out[stop - 1]
        start = stop
    return out
