"""An extended Kalman filter that fuses wheels, gyro, beacon fixes and landmarks consistently.

Beyond the thesis (Sec. 4.6-4.7): instead of switching between sensors by distance from
home (methods 1 and 2), one filter weighs every sensor by a covariance that follows it.

State ``[x_m, y_m, theta_rad, gyro_bias_rad_s]``, and the state blocks configured:

* **prediction** at every motion or gyro message, with the wheel travel of the motion
  input (:class:`~indoorloc.fusion.motion_input.MotionInput`: speeds held between wheel
  samples, for at most ``wheel_timeout_s``) and the heading rate from the gyro minus the
  estimated bias (the thesis's gyro error model, Eq. 9-11: a constant bias, here a slow
  random walk). Without a recent gyro sample the wheels' own yaw rate (Eq. 7-8) is used.
  Position follows the mid-point arc (Eq. 3-7, "midpoint" of
  :mod:`indoorloc.estimators.odometry`);
* **zero-rate update**: while the wheel encoders report no motion the robot cannot
  turn, so each gyro sample measures the bias directly (the thesis subtracts a bias
  measured at standstill, Sec. 4.3; here every stop refines it);
* **beacon fix** (Northstar, thesis Sec. 2.1.2.2): the sensor's x, y, theta in the room
  frame, through the sensor's mounting pose, with the log's ``var_*`` columns as R when
  present, else :class:`BeaconNoise` (noise grows with distance from the projector,
  Sec. 4.7). Northstar's heading-sign ambiguity (Sec. 4.7.2) is met by testing the
  reading's reflections and keeping the one nearest the prediction, or dropping the
  heading when two are equally plausible. A fix stamped ``latency_s`` after it was
  taken (``[sensors.<beacon>.params]`` in meta.toml) is carried forward by the
  dead-reckoned motion since, rather than applied to the wrong pose;
* **landmark** range and bearing from the sensor's mounting pose, against the map
  (``landmarks.csv``, passed as ``landmarks``).

Every update is chi-square gated at the measurement's degrees of freedom, uses the
Joseph form (filterpy's shape), keeps P symmetric, wraps angles in the state and in the
innovation, and records its normalised innovation squared (NIS) in :attr:`EKF.nis_log`.
After :attr:`EKFParams.reacquire_after` gated-out fixes in a row the filter is lost
(kidnapped) and restarts from the fix. The log's ``[calibration]`` table (wheel scales,
epsilon, gyro bias and scale) is applied to the inputs.

One filter, configured (:mod:`~indoorloc.fusion.ekf.options`): state blocks add the
gyro's scale error (``gyro_scale``), the odometry's scales and the camera's range scale
(``odometry_scales``), Northstar's slowly varying errors and its frame's offsets
(``beacon_error``, which also carries an unknown mounting yaw, the in-filter
alternative to :func:`calibrate_mount_yaw`), the errors of Northstar's frame that grow
with distance from the projector (``beacon_geometry``: the spots' misjudged heights),
the landmark sensor's yaw about its stated mount (``landmark_yaw``);
:attr:`EKFParams.min_fix_travel_m` spaces the fixes applied by wheel travel, for fixes
whose errors are shared from one to the next. The registered methods are presets of the one filter
(:mod:`~indoorloc.fusion.ekf.presets`): ``ekf``, ``ekf_filterpy``, ``ekf_coloured``,
``ekf_coloured_thinned``, ``ekf_scale``.

Real logs (the "Real robots" chapter): odometry that holds velocity *commands* (``[source]
odometry_is_commands``) gets the looser ``command_*`` motion noise; their delay and scales
are estimated from the log's landmark sightings by :func:`calibrate_commands` (a
calibration step) and, over the run, by the ``odometry_scales`` block (``ekf_scale``).
Sensors whose successive readings share their error are weighed by ``fix_var_factor``
(:data:`SCALE_EKF_PARAMS`).

Modules: :mod:`~indoorloc.fusion.ekf.models` (motion and measurement models with their
Jacobians), :mod:`~indoorloc.fusion.ekf.options` (settings and state blocks),
:mod:`~indoorloc.fusion.ekf.core` (the filter), :mod:`~indoorloc.fusion.ekf.presets`
(the registered methods).
"""

# the private helpers are re-exported for the package's neighbours (batch EKF, UKF, PF,
# marker map) and tests
from ...logs.sensors import sensor_mount, sensor_param
from . import kernels
from .core import EKF, motion_input
from .core import _calibration as _calibration
from .core import _chi2_gates as _chi2_gates
from .core import _diag3 as _diag3
from .models import (
    BeaconNoise,
    beacon_model,
    landmark_model,
    process_noise,
    sensor_xy,
    unicycle_mean,
    unicycle_step,
)
from .models import _landmark_map as _landmark_map
from .models import _wrap as _wrap
from .options import (
    BLOCKS,
    SCALE_EKF_PARAMS,
    THINNED_FIX_PARAMS,
    BeaconErrorParams,
    BeaconGeometryParams,
    EKFParams,
    GyroScaleParams,
    LandmarkYawParams,
    OdometryScaleParams,
    StateBlock,
)
from .presets import ColouredBeaconEKF, FilterpyEKF, Preset, ScaleEKF, ThinnedColouredEKF

__all__ = [
    "BLOCKS",
    "EKF",
    "SCALE_EKF_PARAMS",
    "THINNED_FIX_PARAMS",
    "BeaconErrorParams",
    "BeaconGeometryParams",
    "BeaconNoise",
    "ColouredBeaconEKF",
    "EKFParams",
    "FilterpyEKF",
    "GyroScaleParams",
    "LandmarkYawParams",
    "OdometryScaleParams",
    "Preset",
    "ScaleEKF",
    "StateBlock",
    "ThinnedColouredEKF",
    "beacon_model",
    "kernels",
    "landmark_model",
    "motion_input",
    "process_noise",
    "sensor_mount",
    "sensor_param",
    "sensor_xy",
    "unicycle_mean",
    "unicycle_step",
]
