"""The thesis's wheelbase factor epsilon (Sec. 4.2, Eq. 8) from turns checked by a protractor.

Eq. 8 divides the wheel-speed difference by ``D epsilon`` instead of ``D``:
``theta_dot = (V_R - V_L) / (D epsilon)``. Odometry computed with ``epsilon = 1`` turns
by ``phi_odo``; the robot really turns ``phi_true = phi_odo / epsilon``. The thesis took
ten turns, read each real angle off a protractor, and chose epsilon by trial and error
from the average difference. Here both ways:

- :func:`epsilon_trial_and_error`: the thesis's way, trying candidate values a step
  apart (as one would by hand) and keeping the one whose mean difference is smallest;
- :func:`epsilon_least_squares`: the least-squares fit of ``phi_ref = k phi_odo``
  (``k = 1/epsilon``) with the protractor's reading error as the noise, which also
  gives the uncertainty of epsilon.

The protractor noise is on the reference side, so the fit regresses the reference on
odometry (odometry angles here are taken as exact: encoder quantisation is a
hundredth of a degree, the protractor about a degree).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "EpsilonEstimate",
    "epsilon_least_squares",
    "epsilon_trial_and_error",
]


def _angles(odo_rad, ref_rad) -> tuple[np.ndarray, np.ndarray]:
    odo = np.asarray(odo_rad, dtype=float).ravel()
    ref = np.asarray(ref_rad, dtype=float).ravel()
    if odo.shape != ref.shape:
        raise ValueError(f"odometry and reference turn counts differ: {odo.size} vs {ref.size}")
    if odo.size < 2:
        raise ValueError("need at least two turns to estimate epsilon and its uncertainty")
    if not (np.all(np.isfinite(odo)) and np.all(np.isfinite(ref))):
        raise ValueError("turn angles must be finite")
    if not np.any(odo):
        raise ValueError("all odometry turn angles are zero: nothing to calibrate")
    return odo, ref


@dataclass(frozen=True)
class EpsilonEstimate:
    """An estimate of epsilon (Eq. 8) with its one-sigma uncertainty."""

    epsilon: float
    std: float
    """One-sigma uncertainty of epsilon (from the residual scatter)."""
    residual_std_rad: float
    """Scatter of the reference about the fitted line: the protractor's error, rad."""
    n_turns: int


def epsilon_least_squares(odo_rad, ref_rad, ref_std_rad: float | None = None) -> EpsilonEstimate:
    """Least-squares epsilon from turns measured by odometry (epsilon = 1) and a reference.

    Fits ``ref = k odo`` through the origin: ``k = sum(odo ref) / sum(odo^2)``,
    ``var(k) = s^2 / sum(odo^2)``, and returns ``epsilon = 1/k`` with
    ``std(epsilon) = std(k) / k^2`` (first order; the relative error is ~1e-4 here).

    Parameters
    ----------
    odo_rad, ref_rad : array_like, shape (n,)
        Each turn's angle from odometry with epsilon = 1 and from the reference
        (protractor), rad, signed.
    ref_std_rad : float, optional
        The reference's known reading error; by default estimated from the residuals
        (``n - 1`` degrees of freedom).
    """
    odo, ref = _angles(odo_rad, ref_rad)
    sxx = float(odo @ odo)
    k = float(odo @ ref) / sxx
    if k <= 0:
        raise ValueError("odometry and reference turn in opposite directions: check the signs")
    resid = ref - k * odo
    s = math.sqrt(float(resid @ resid) / (odo.size - 1))
    sigma = s if ref_std_rad is None else float(ref_std_rad)
    std_k = sigma / math.sqrt(sxx)
    return EpsilonEstimate(1.0 / k, std_k / k**2, s, odo.size)


def epsilon_trial_and_error(odo_rad, ref_rad, step: float = 0.01, span: float = 0.2) -> float:
    """The thesis's procedure: try epsilon in steps of ``step`` around 1, keep the best.

    "Best" is the candidate whose corrected odometry ``odo / epsilon`` differs least, on
    average, from the protractor (the thesis's "difference ... on average"). Its
    resolution is the step: the answer is on the grid ``1 + j * step``.
    """
    odo, ref = _angles(odo_rad, ref_rad)
    if step <= 0 or span <= 0:
        raise ValueError("step and span must be positive")
    n = round(span / step)
    candidates = 1.0 + step * np.arange(-n, n + 1)
    mean_diff = np.abs((odo[None, :] / candidates[:, None] - ref[None, :]).mean(axis=1))
    return float(candidates[np.argmin(mean_diff)])
