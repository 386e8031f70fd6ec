"""The odometry's distance scale from straight runs over a measured line (beyond the thesis).

The thesis sets out to compensate the wheelbase and the wheel-radius differences
(Sec. 4.2), but its one parameter epsilon (Eq. 8) corrects the wheelbase, with both
wheels assumed equal and at their nominal radius, so a common error of the wheels'
effective rolling radius (a loaded or worn tyre) goes straight into every distance
odometry reports. Neither
UMBmark's squares nor the protractor turns can see it: a square driven on odometry
closes whatever the wheels' size, and a turn on the spot depends on the ratio of the
radius to the wheelbase, which epsilon absorbs. A straight run over a measured
distance does: the robot drives what it believes is ``L`` metres along a ruled line
(the thesis's experiment-1 axes are such lines) and a ruler reads what it really drove.

With odometry distances ``d_odo`` (exact to an encoder tick) and ruler readings
``d_ref = c d_odo + e`` (``e`` the ruler's reading error), the least-squares scale is
``c = sum(d_odo d_ref) / sum(d_odo^2)``; applied to both wheels it is the ``c_left``,
``c_right`` of the ``[calibration]`` table (multiplied into any UMBmark ratio).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["DistanceScaleEstimate", "distance_scale"]


@dataclass(frozen=True)
class DistanceScaleEstimate:
    """True distance per odometry distance, with its standard error."""

    scale: float
    """``c``: true travel = c x odometry travel (below 1 when the tyres roll small)."""
    std: float
    """Standard error of ``scale`` from the ruler's reading error."""
    runs: int


def distance_scale(odometry_m, measured_m, ruler_std_m: float) -> DistanceScaleEstimate:
    """Least-squares fit of ``measured = c * odometry`` (module docstring).

    Parameters
    ----------
    odometry_m, measured_m : array (N,)
        Distance of each run by odometry (nominal wheels) and by the ruler.
    ruler_std_m : float
        Std of one ruler reading (the error is on the measured side).
    """
    odo = np.asarray(odometry_m, dtype=float).ravel()
    ref = np.asarray(measured_m, dtype=float).ravel()
    if odo.shape != ref.shape:
        raise ValueError(f"odometry and measured run counts differ: {odo.size} vs {ref.size}")
    if odo.size < 1 or not np.all(np.isfinite(odo)) or not np.all(np.isfinite(ref)):
        raise ValueError("need at least one run with finite distances")
    if not np.all(odo > 0):
        raise ValueError("odometry distances must be positive (straight runs forward)")
    if not ruler_std_m > 0:
        raise ValueError(f"ruler_std_m must be positive, got {ruler_std_m}")
    ss = float(np.dot(odo, odo))
    return DistanceScaleEstimate(
        scale=float(np.dot(odo, ref) / ss), std=ruler_std_m / math.sqrt(ss), runs=odo.size
    )
