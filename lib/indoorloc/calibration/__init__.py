"""Calibration of odometry and gyro (thesis Sec. 2.1.2.1, 4.2, 4.3).

- :mod:`.umbmark`: Borenstein & Feng's UMBmark (wheel-diameter ratio E_d, wheelbase E_b);
- :mod:`.epsilon`: the thesis's wheelbase factor epsilon (Eq. 8) from protractor turns;
- :mod:`.gyro`: gyro bias at rest, Allan deviation, standing time, scale factor;
- :mod:`.results`: the results as the ``[calibration]`` table of a log's ``meta.toml``
  that the fusion methods read (:class:`indoorloc.fusion.odometry.Calibration`).
"""

from .epsilon import EpsilonEstimate, epsilon_least_squares, epsilon_trial_and_error
from .gyro import (
    AllanNoise,
    BiasEstimate,
    ScaleEstimate,
    allan_deviation,
    bias_from_stationary,
    fit_allan_noise,
    scale_from_turns,
    stand_still_time,
    stationary_mask,
)
from .results import Calibration, calibrated_robot, from_epsilon, from_gyro, from_umbmark
from .umbmark import (
    UmbmarkResult,
    centre_of_gravity,
    emax_syst,
    predicted_return_errors,
    square_return_error,
    umbmark,
    umbmark_exact,
)

__all__ = [
    "AllanNoise",
    "BiasEstimate",
    "Calibration",
    "EpsilonEstimate",
    "ScaleEstimate",
    "UmbmarkResult",
    "allan_deviation",
    "bias_from_stationary",
    "calibrated_robot",
    "centre_of_gravity",
    "emax_syst",
    "epsilon_least_squares",
    "epsilon_trial_and_error",
    "fit_allan_noise",
    "from_epsilon",
    "from_gyro",
    "from_umbmark",
    "predicted_return_errors",
    "scale_from_turns",
    "square_return_error",
    "stand_still_time",
    "stationary_mask",
    "umbmark",
    "umbmark_exact",
]
