"""UMBmark: systematic odometry errors from return errors on a square path.

Borenstein & Feng, "Measurement and Correction of Systematic Odometry Errors in Mobile
Robots", IEEE T-RA 12(6), 1996. The robot drives an ``L`` x ``L`` square (4 m in the
paper) guided by its own odometry, with on-the-spot 90 deg turns, n times clockwise and
n times anticlockwise (n = 5). At the end its odometry says "back at the start"; the
*return error* is where it really is, minus where odometry says it is.

Conventions (REP 103, standard heading): the start pose is the origin facing +x, the
first leg runs along +x, the clockwise square turns right (its second leg runs along -y)
and the anticlockwise square turns left. A return error is ``(x_true - x_odo,
y_true - y_odo)``. With these conventions the paper's formulas hold as printed:

- alpha (rad): how much each 90 deg turn falls short of 90 deg, caused by a wrong
  wheelbase (type A). It moves both clusters the same way in x:
  ``x_cg,cw + x_cg,ccw = -4 alpha L``.
- beta (rad): how far the robot's heading curves (anticlockwise positive) over one leg,
  caused by unequal wheel diameters (type B). It moves the clusters apart in x:
  ``x_cg,cw - x_cg,ccw = -4 beta L``.

Then ``R = (L/2) / sin(beta/2)`` is the radius of the curved leg, ``E_d = D_R / D_L =
(R + b/2) / (R - b/2)``, ``E_b = (pi/2) / (pi/2 - alpha) = b_actual / b_nominal`` and the
wheel factors ``c_L = 2 / (E_d + 1)``, ``c_R = 2 / (1/E_d + 1)`` keep the mean
diameter. The y coordinates give the same two angles a second time
(``y_cw - y_ccw = -4 alpha L``, ``y_cw + y_ccw = -4 beta L``); the paper uses x.

These formulas are first order in alpha and beta. A 3 % wheelbase error already makes
``alpha`` 2.6 deg and return errors of a metre, where the second-order terms are tens of
centimetres; :func:`umbmark_exact` fits the same two angles to the exact geometry of the
square (turns of ``90 deg - alpha``, legs that are circular arcs turning by ``beta``),
using all four coordinates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

__all__ = [
    "UMBMARK_RUNS_PER_DIRECTION",
    "UMBMARK_SIDE_M",
    "UmbmarkResult",
    "centre_of_gravity",
    "emax_syst",
    "predicted_return_errors",
    "square_return_error",
    "umbmark",
    "umbmark_exact",
]

UMBMARK_SIDE_M = 4.0
"""Side of the square in the paper (4 m)."""
UMBMARK_RUNS_PER_DIRECTION = 5
"""Runs per direction in the paper (5 clockwise, 5 anticlockwise)."""


def _errors(errors_xy, what: str) -> np.ndarray:
    e = np.asarray(errors_xy, dtype=float)
    if e.ndim != 2 or e.shape[1] != 2 or len(e) == 0:
        raise ValueError(f"{what}: expected return errors of shape (n, 2), got {e.shape}")
    if not np.all(np.isfinite(e)):
        raise ValueError(f"{what}: return errors must be finite")
    return e


def centre_of_gravity(errors_xy) -> np.ndarray:
    """Centre of gravity (x_cg, y_cg) of a direction's return errors (UMBmark Eq. 3), m."""
    return _errors(errors_xy, "return errors").mean(axis=0)


def emax_syst(errors_cw_xy, errors_ccw_xy) -> float:
    """UMBmark's measure of systematic odometry error, ``max(r_cg,cw, r_cg,ccw)`` (m)."""
    return float(
        max(
            np.hypot(*centre_of_gravity(errors_cw_xy)),
            np.hypot(*centre_of_gravity(errors_ccw_xy)),
        )
    )


@dataclass(frozen=True)
class UmbmarkResult:
    """What UMBmark finds from one set of runs (units in the names; angles in rad)."""

    side_m: float
    wheelbase_nominal_m: float
    cg_cw_m: tuple[float, float]
    cg_ccw_m: tuple[float, float]
    alpha_rad: float
    """Shortfall of each 90 deg turn (type A, wheelbase), from x."""
    beta_rad: float
    """Curvature of one leg, anticlockwise positive (type B, wheel diameters), from x."""
    radius_m: float
    """Radius of the curved leg, ``(L/2) / sin(beta/2)`` (inf when beta = 0)."""
    e_d: float
    """Wheel-diameter ratio D_R / D_L."""
    e_b: float
    """Wheelbase ratio b_actual / b_nominal."""
    c_left: float
    c_right: float
    emax_syst_m: float
    method: str = "linear"
    """``"linear"``: the paper's formulas; ``"exact"``: :func:`umbmark_exact`."""

    @property
    def wheelbase_actual_m(self) -> float:
        """``b_actual = E_b b_nominal``."""
        return self.e_b * self.wheelbase_nominal_m


def umbmark(errors_cw_xy, errors_ccw_xy, side_m: float, wheelbase_m: float) -> UmbmarkResult:
    """Systematic error parameters from clockwise and anticlockwise return errors
    (UMBmark's formulas, first order in alpha and beta).

    Parameters
    ----------
    errors_cw_xy, errors_ccw_xy : array_like, shape (n, 2)
        Return errors (true minus odometry), metres, in the conventions of the module
        docstring.
    side_m : float
        Side ``L`` of the square.
    wheelbase_m : float
        Nominal wheelbase ``b`` the odometry used.
    """
    _check_geometry(side_m, wheelbase_m)
    xcw, _ = centre_of_gravity(errors_cw_xy)
    xccw, _ = centre_of_gravity(errors_ccw_xy)
    alpha = (xcw + xccw) / (-4.0 * side_m)
    beta = (xcw - xccw) / (-4.0 * side_m)
    radius = math.inf if beta == 0.0 else (side_m / 2.0) / math.sin(beta / 2.0)
    return _result(
        alpha, beta, radius, wheelbase_m, wheelbase_m, side_m, errors_cw_xy, errors_ccw_xy, "linear"
    )


def square_return_error(alpha_rad: float, beta_rad: float, side_m: float, clockwise: bool):
    """Exact return error (x, y), m, of a square whose turns fall short by ``alpha`` and
    whose legs are circular arcs of length ``side_m`` turning by ``beta`` (anticlockwise
    positive); odometry believes it drove the perfect square."""
    sign = -1.0 if clockwise else 1.0
    chord = side_m * np.sinc(beta_rad / (2.0 * np.pi))  # chord of an arc of length L
    x = y = theta = 0.0
    for _ in range(4):
        x += chord * math.cos(theta + beta_rad / 2.0)
        y += chord * math.sin(theta + beta_rad / 2.0)
        theta += beta_rad + sign * (math.pi / 2.0 - alpha_rad)
    return np.array([x, y])


def umbmark_exact(errors_cw_xy, errors_ccw_xy, side_m: float, wheelbase_m: float) -> UmbmarkResult:
    """UMBmark's two angles fitted to the exact square geometry (not linearised).

    Least squares (:func:`scipy.optimize.least_squares`) of the four centre-of-gravity
    coordinates on :func:`square_return_error`, started from the paper's linear
    solution. The leg radius is then ``R = L / beta`` and ``E_d`` uses the fitted
    wheelbase ``E_b b`` (the curvature of a leg depends on the true wheelbase).
    """
    _check_geometry(side_m, wheelbase_m)
    cg = np.concatenate([centre_of_gravity(errors_cw_xy), centre_of_gravity(errors_ccw_xy)])
    first = umbmark(errors_cw_xy, errors_ccw_xy, side_m, wheelbase_m)

    def residual(p):
        a, b = p
        model = np.concatenate(
            [square_return_error(a, b, side_m, True), square_return_error(a, b, side_m, False)]
        )
        return (model - cg) / side_m

    fit = least_squares(residual, [first.alpha_rad, first.beta_rad], xtol=1e-14, ftol=1e-14)
    alpha, beta = (float(v) for v in fit.x)
    radius = math.inf if beta == 0.0 else side_m / beta
    b_actual = (math.pi / 2.0) / (math.pi / 2.0 - alpha) * wheelbase_m
    return _result(
        alpha, beta, radius, wheelbase_m, b_actual, side_m, errors_cw_xy, errors_ccw_xy, "exact"
    )


def _check_geometry(side_m: float, wheelbase_m: float) -> None:
    if not (side_m > 0 and wheelbase_m > 0):
        raise ValueError(f"side_m and wheelbase_m must be positive, got {side_m}, {wheelbase_m}")


def _result(alpha, beta, radius, b_nominal, b_for_ed, side_m, cw, ccw, method) -> UmbmarkResult:
    half_b = b_for_ed / 2.0
    if math.isinf(radius):
        e_d = 1.0
    elif abs(radius) <= half_b:
        raise ValueError(
            f"return errors imply a leg radius of {radius:.3g} m, inside the wheelbase: "
            "not a systematic error UMBmark can model"
        )
    else:
        e_d = (radius + half_b) / (radius - half_b)
    if abs(alpha) >= math.pi / 2:
        raise ValueError(f"alpha = {math.degrees(alpha):.1f} deg: the 90 deg turns are not turns")
    e_b = (math.pi / 2.0) / (math.pi / 2.0 - alpha)
    return UmbmarkResult(
        side_m=float(side_m),
        wheelbase_nominal_m=float(b_nominal),
        cg_cw_m=tuple(float(v) for v in centre_of_gravity(cw)),
        cg_ccw_m=tuple(float(v) for v in centre_of_gravity(ccw)),
        alpha_rad=float(alpha),
        beta_rad=float(beta),
        radius_m=float(radius),
        e_d=float(e_d),
        e_b=float(e_b),
        c_left=2.0 / (e_d + 1.0),
        c_right=2.0 / (1.0 / e_d + 1.0),
        emax_syst_m=emax_syst(cw, ccw),
        method=method,
    )


def predicted_return_errors(
    e_d: float, e_b: float, side_m: float, wheelbase_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """First-order return errors (cw, ccw), m, of a robot with ratios E_d and E_b.

    The inverse of :func:`umbmark` (exactly, for these linearised errors):
    ``cw = -2 L (alpha + beta, alpha + beta)``, ``ccw = 2 L (beta - alpha, alpha - beta)``.
    """
    alpha = math.pi / 2.0 * (1.0 - 1.0 / e_b)
    if e_d == 1.0:
        beta = 0.0
    else:
        radius = wheelbase_m / 2.0 * (e_d + 1.0) / (e_d - 1.0)
        beta = 2.0 * math.asin(side_m / (2.0 * radius))
    cw = -2.0 * side_m * np.array([alpha + beta, alpha + beta])
    ccw = 2.0 * side_m * np.array([beta - alpha, alpha - beta])
    return cw, ccw
