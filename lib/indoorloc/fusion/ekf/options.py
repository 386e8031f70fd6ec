"""The EKF's options: its settings, and the state blocks that configuration switches on.

One filter (:class:`~indoorloc.fusion.ekf.core.EKF`) carries the pose and the gyro bias;
each block below adds states for one error the plain filter takes as noise, and says how
they move and how they enter the measurements (state augmentation: Bar-Shalom, Li and
Kirubarajan 2001, Sec. 8.3). A filter is configured by naming its blocks,
``EKF(..., blocks=("odometry_scales",))``, or by giving their settings,
``EKF(..., blocks=(GyroScaleParams(std=0.01),))``:

``gyro_scale`` (:class:`GyroScaleParams`, 1 state)
    the gyro's scale-factor error of thesis Eq. 10, a Gauss-Markov state (Eq. 11);
``odometry_scales`` (:class:`OdometryScaleParams`, 3 states)
    the odometry's speed and yaw-rate scales and the landmark sensor's range scale;
``landmark_yaw`` (:class:`LandmarkYawParams`, 1 state)
    the landmark sensor's yaw about the mount the log states;
``beacon_error`` (:class:`BeaconErrorParams`, 6 states)
    Northstar's slowly varying errors and its frame's constant offsets;
``beacon_geometry`` (:class:`BeaconGeometryParams`, 2 states)
    the errors of Northstar's frame that grow with distance from its projector: a scale
    and a heading gradient across the spots' axis (the spots' heights, Eq. B1).

Blocks sit in the state in that order after ``[x, y, theta, bias]``. Settings that are
not states, such as one fix per travelled distance (:data:`THINNED_FIX_PARAMS`), are
fields of :class:`EKFParams`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ...logs.sensors import sensor_param
from ..motion_input import STATIONARY_SPEED_M_S, WHEEL_TIMEOUT_S
from ..noise import beacon_variances
from .models import BeaconNoise, _wrap, sensor_xy

__all__ = [
    "BLOCKS",
    "SCALE_EKF_PARAMS",
    "THINNED_FIX_PARAMS",
    "BeaconError",
    "BeaconErrorParams",
    "BeaconGeometry",
    "BeaconGeometryParams",
    "EKFParams",
    "GyroScale",
    "GyroScaleParams",
    "LandmarkYaw",
    "LandmarkYawParams",
    "OdometryScaleParams",
    "OdometryScales",
    "StateBlock",
    "make_blocks",
]


@dataclass(frozen=True)
class EKFParams:
    """Every tunable of :class:`EKF`, with units and the reason for its default."""

    travel_var_m2_per_m: float = 4e-4
    """Along-track variance per metre travelled: 2 cm after 1 m (wheel size error, slip)."""
    lateral_var_m2_per_m: float = 1e-4
    """Cross-track variance per metre (1 cm after 1 m): keeps P well conditioned."""
    travel_var_m2_per_s: float = 0.0
    """Along-track variance per second while moving: a speed sample's own white error
    (``[sensors.NAME.noise] v_std_m_s``, :func:`indoorloc.fusion.noise.per_second_var`)."""
    wheel_heading_var_rad2_per_s: float = 0.0
    """Heading variance per second from the wheels' yaw rate while moving (stated
    ``omega_std_rad_s``, as ``travel_var_m2_per_s``)."""
    gyro_rate_var_rad2_s: float = 1e-6
    """Heading random walk from the gyro (rad^2/s): ADXRS150's 0.05 deg/s/sqrt(Hz) is
    7.6e-7."""
    gyro_scale_var_per_rad: float = 1e-4
    """Heading variance per radian turned on the gyro: a 1 % scale-factor uncertainty
    left after calibration (Eq. 10), spread as a random walk in the angle turned."""
    wheel_heading_var_rad2_per_m: float = 1e-3
    """Heading variance per metre when the wheels give the yaw (no gyro): 1.8 deg/m."""
    wheel_heading_var_rad2_per_rad: float = 4e-3
    """Heading variance per radian turned on the wheels (wheelbase error, Eq. 8)."""
    bias_rw_var_rad2_s3: float = 1e-9
    """Bias random walk (rad/s)^2 per s: Eq. 9 says constant; a little freedom for drift."""
    gyro_sample_std_rad_s: float = 0.006
    """Std of one gyro sample (0.05 deg/s/sqrt(Hz) at ~50 Hz bandwidth): the zero-rate
    update's measurement noise."""
    gyro_timeout_s: float = 0.5
    """Use the wheels' yaw rate when the last gyro sample is older than this."""
    wheel_timeout_s: float = WHEEL_TIMEOUT_S
    """Hold the last wheel/odometry sample's speeds this long at most; past it the robot
    moves no further until the next sample, which then brings the gap's whole travel
    (:class:`~indoorloc.fusion.motion_input.MotionInput`)."""
    stationary_speed_m_s: float = STATIONARY_SPEED_M_S
    """Both wheels slower than this (or no tick) counts as standing still."""
    initial_xy_std_m: float = 0.02
    """Start pose is the surveyed home (thesis Sec. 4.9.3): 2 cm."""
    initial_theta_std_rad: float = math.radians(1.0)
    initial_bias_std_rad_s: float = math.radians(0.5)
    """Prior on the bias: the thesis measured 0.3 deg/s (Sec. 4.3)."""
    beacon: BeaconNoise = field(default_factory=BeaconNoise)
    landmark_range_std_m: float = 0.05
    landmark_range_rel: float = 0.02
    """Range std is max(landmark_range_std_m, landmark_range_rel * range)."""
    landmark_bearing_std_rad: float = math.radians(2.0)
    gate_prob: float = 0.999
    """Chi-square gate: accept an innovation inside this quantile for its dof."""
    flip_axis_rad: float = 0.0
    """Northstar measures its heading in its own room frame (x from spot 1 to spot 2) and
    its sign error (Sec. 4.7.2) negates it there: theta -> 2 * axis - theta, axis 0."""
    flip_half_turn: bool = True
    """Also test theta + pi (a detector that swaps its two spots)."""
    reacquire_after: int = 10
    """After this many consecutive gated-out beacon fixes the filter is lost (kidnapped):
    reset the pose to the next fix."""
    beacon_latency_s: float | None = None
    """Age of a beacon fix when it is stamped (Northstar: up to 100 ms); None reads
    ``[sensors.<beacon>.params] latency_s`` from meta.toml, else 0."""
    use_beacon_heading: bool = True
    """False: beacon fixes update position only (used to calibrate a mounting yaw)."""
    fix_var_factor: float = 1.0
    """Multiplies the variance of every absolute update (beacon fix, landmark sighting).
    1 for a sensor whose errors are independent from one reading to the next (the
    simulator's); more for a real one whose successive readings share their error, which
    a filter that takes them as independent would overweight (:data:`SCALE_EKF_PARAMS`)."""
    min_fix_travel_m: float = 0.0
    """Apply a beacon fix only once the wheels have carried the robot this far (mean of
    the two wheels' absolute travel, so turning on the spot counts) since the last
    accepted fix; the first fix, and every fix while the last one was gated out (so a
    lost filter can reacquire), is always applied. 0 applies every fix. For a sensor
    whose fixes share their error at a place (Northstar's moving window and ceiling
    field), so that a stop does not hand the filter hundreds of copies of one bias."""
    command_travel_var_m2_per_m: float = 4e-3
    """Along-track variance per metre when the odometry holds velocity COMMANDS
    (``[source] odometry_is_commands``): a command is not a measurement of the motion
    (acceleration limits, slip, a calibrated but imperfect scale): 6 cm after 1 m."""
    command_lateral_var_m2_per_m: float = 1e-3
    """Cross-track variance per metre on commands (3 cm after 1 m)."""
    command_heading_var_rad2_per_m: float = 4e-2
    """Heading variance per metre on commands (11 deg/m): commanded turns are executed
    loosely, and there is no gyro to catch it."""
    command_heading_var_rad2_per_rad: float = 4e-2
    """Heading variance per radian turned on commands (a 20 % turn-rate error)."""


@dataclass(frozen=True)
class GyroScaleParams:
    """The gyro scale-factor error as a first-order Gauss-Markov state (thesis Eq. 10-11)."""

    std: float = 0.02
    """Stationary std of the scale error (2 %: a typical MEMS gyro's spec)."""
    time_constant_s: float = 1000.0
    """Correlation time T_s of Eq. 11: slow, a calibration error rather than noise."""


@dataclass(frozen=True)
class BeaconErrorParams:
    """Northstar's slowly varying errors as states (coloured measurement noise).

    The thesis's Northstar figures (Sec. 4.7) are errors *after* a 20-point average:
    they do not average away, so they are systematic at a place (ceiling relief,
    projector tilt) and, in heading, partly a constant offset (the detector's yaw in its
    housing). Treating such fixes as independent makes a filter overconfident; carrying
    the errors as states (Bar-Shalom et al. 2001, Sec. 8.3: coloured noise by state
    augmentation) keeps it honest.

    The fix's total error std is the filter's own :attr:`EKFParams.beacon` (the log's
    ``var_*`` columns where it has them): the one statement of the beacon's noise that
    the log's ``[sensors.NAME.noise]`` and ``--param xy_std_m`` set, split here into its
    white and slow parts.
    """

    corr_length_m: float = 0.5
    """Travel over which the slowly varying error decorrelates (the ceiling's relief as
    the detector sees it changes; a choice: the thesis gives none)."""
    white_frac: float = 0.5
    """Share of a fix's error variance that is new in every frame; the rest is the slow
    part. The simulator's fixes have a lag-one error correlation of 0.93 at 10 Hz, but
    the exponential correlation is only a model of it: among 0.1, 0.3 and 0.5, one
    half gave the best ATE and NEES on simulated experiment 2, seed 0 (the chapter
    scores seed 1)."""
    offset_xy_std_m: float = 0.1
    """Prior on a constant position offset of the beacon's room frame (a tilted
    projector, a mis-surveyed origin): the thesis's 5-6 cm near home, doubled."""
    theta_offset_std_rad: float = math.radians(5.0)
    """Prior on the constant heading offset (thesis: 2-5 deg heading error near home)."""
    offset_rw_var_s: float = 1e-8
    """Random walk of the offsets (m^2/s and rad^2/s): constants, with a little freedom."""


@dataclass(frozen=True)
class OdometryScaleParams:
    """The odometry's speed and yaw-rate scales and the range scale: ``odometry_scales``."""

    std: float = 0.1
    """Prior std of each scale around 1 (10 %: commanded velocities overstate the motion
    by about that much, Leung et al. 2011; encoders after UMBmark are far better)."""
    rw_var_per_m: float = 1e-6
    """Random walk of each scale per metre travelled (a tyre wears, a battery sags)."""
    range_std: float = 0.05
    """Prior std of the landmark sensor's range scale around 1: a camera that ranges by
    a landmark's apparent size errs in proportion if its focal length is off (5 %)."""


@dataclass(frozen=True)
class LandmarkYawParams:
    """Prior of the ``landmark_yaw`` block (:class:`LandmarkYaw`)."""

    std: float = math.radians(3.0)
    """Std of the landmark sensor's true yaw about the mount meta.toml states: a mount
    measured by hand (a square and a tape) is good to a few degrees."""


@dataclass(frozen=True)
class BeaconGeometryParams:
    """Prior of the ``beacon_geometry`` block (:class:`BeaconGeometry`, Eq. B1-B2): how
    well the ceiling's height at each spot is known, and the installation's geometry.

    The geometry is read from the beacon's ``[sensors.NAME.params]`` in meta.toml where
    the log states it (``ceiling_height_m``, ``detector_height_m``,
    ``spot_separation_m``); these values stand in where it does not.
    """

    spot_height_std_m: float = 0.02
    """Std of each spot's height against the height the detector is told: a ceiling
    measured with a tape, its tiles and beams uneven by a couple of centimetres."""
    ceiling_height_m: float = 2.44
    """Ceiling height above the floor (Northstar's reference 8 ft ceiling)."""
    detector_height_m: float = 0.30
    """Height of the detector's lens above the floor (on top of a Pioneer 3-DX)."""
    spot_separation_m: float = 1.0
    """Distance between the two spots on the ceiling."""

    def geometry(self, meta: dict | None) -> tuple[float, float]:
        """(height of the ceiling above the detector, spot separation), metres."""
        get = lambda key: float(sensor_param(meta, "beacon", key, getattr(self, key)))  # noqa: E731
        return get("ceiling_height_m") - get("detector_height_m"), get("spot_separation_m")

    def priors(self, meta: dict | None) -> tuple[float, float]:
        """(scale std, gradient std in rad/m) for a log's ``meta`` (Eq. B2)."""
        h, spacing = self.geometry(meta)
        d = self.spot_height_std_m / h
        return d / math.sqrt(2.0), math.sqrt(2.0) * d / spacing


SCALE_EKF_PARAMS = replace(EKFParams(), landmark_range_rel=0.04, fix_var_factor=4.0)
"""``ekf_scale``'s settings: :class:`EKFParams` with real sensors' errors. One MRCLAM
range reading errs by 4 % of the range against Vicon (Leung et al. 2011); successive
readings share their error: the relative range errors of two sightings of one landmark
within 1 s correlate at 0.95 (MRCLAM, against Vicon), the position errors of two
fiducial fixes from one marker at 0.5-0.8 (ENMT482, against its SLAM pose). A filter
that takes such readings as independent overweights them, so it is told four times their
variance (twice the spread: a run of sightings is worth a few). The simulator's sensors
have independent errors and keep the defaults. Held out
(:func:`indoorloc.fix_noise.fix_settings_held_out`), the log score picks this factor on
both halves of MRCLAM; on both halves of ENMT482 it picks a fix weighed less (8 to 16,
or a fix per 0.1 m of travel), since the fiducials at a stop repeat one error."""


THINNED_FIX_PARAMS = replace(EKFParams(), min_fix_travel_m=0.05)
"""``ekf_coloured_thinned``'s settings: :class:`EKFParams` with one beacon fix per 5 cm
of wheel travel. Northstar's fix is a 20-frame moving average at 10 Hz, so successive
fixes share 19 of their 20 frames, and the ceiling field that biases them varies over
``NorthstarParams.halo_corr_length_m`` (0.5 m): 5 cm is a tenth of that, so at a 20 s
stop the filter meets one fix instead of 200 copies of one bias."""


class StateBlock:
    """States that configuration adds to the EKF, and how they enter its equations.

    ``index`` is the first of the block's ``size`` states in the filter's state; the
    filter sets it. Every hook defaults to leaving the equations as they are.
    """

    name: str = ""
    size: int = 0

    def __init__(self, params):
        self.params = params
        self.index = -1

    def prior(self, est, x: np.ndarray, P: np.ndarray) -> None:
        """Set the block's entries of the start state ``x`` and covariance ``P``."""

    def motion(self, x, dP: float, w: float, gyro: bool) -> tuple[float, float]:
        """The travel and (raw) rate that the unicycle step integrates."""
        return dP, w

    def predict(self, x, x_new, F, Q, dt: float, dP: float, w: float, gyro: bool, g_th):
        """The block's dynamics: its rows of ``x_new``, ``F`` and ``Q`` in place."""

    def beacon(self, x, pred, H):
        """A beacon fix's prediction (px, py, ptheta) and H with the block's errors."""
        return pred, H

    def landmark(self, x, pred, H, landmark_xy):
        """The predicted (range, bearing) of the landmark mapped at ``landmark_xy`` and H,
        with the block's errors."""
        return pred, H

    def before_beacon(self, est, d: dict) -> dict:
        """A beacon fix's message as the update reads it (after its travel gate)."""
        return d


class GyroScale(StateBlock):
    """The gyro scale error ``s`` of Eq. 10, ``omega = (omega_gyro - b) / (1 + s)``.

    It must follow the bias: :func:`~indoorloc.fusion.ekf.models.unicycle_step` takes it
    as the fifth state and gives its Jacobian and its Gauss-Markov decay (Eq. 11).
    """

    name, size = "gyro_scale", 1

    def prior(self, est, x, P):
        P[self.index, self.index] = self.params.std**2

    def predict(self, x, x_new, F, Q, dt, dP, w, gyro, g_th):
        i = self.index
        Q[i, i] += self.params.std**2 * (1.0 - F[i, i] ** 2)


class OdometryScales(StateBlock):
    """Speed and yaw-rate scales ``k_v``, ``k_w`` of the odometry, range scale ``k_r``.

    Travel is ``k_v dP`` and, without a gyro, the turn ``k_w omega dt``; a landmark's
    range reads ``k_r r``. The absolute updates observe the scales over the run, so an
    odometry source that misstates the motion (commanded velocities; an uncalibrated
    wheel) and a camera whose ranges are stretched are corrected in the filter.
    """

    name, size = "odometry_scales", 3

    def prior(self, est, x, P):
        i, p = self.index, self.params
        x[i : i + 3] = 1.0
        P[i, i] = P[i + 1, i + 1] = p.std**2
        P[i + 2, i + 2] = p.range_std**2

    def motion(self, x, dP, w, gyro):
        i = self.index
        return x[i] * dP, (w if gyro else x[i + 1] * w)

    def predict(self, x, x_new, F, Q, dt, dP, w, gyro, g_th):
        i = self.index
        th = float(x[2])  # floats: numpy's scalars cost more per operation than the maths
        m = th + 0.5 * _wrap(float(x_new[2]) - th)
        F[0, i], F[1, i] = dP * math.cos(m), dP * math.sin(m)  # d(x, y)/d k_v
        if not gyro:
            F[:4, i + 1] = g_th[:4] * (w * dt)  # the turn k_w w dt enters like heading noise
        Q[i, i] = Q[i + 1, i + 1] = self.params.rw_var_per_m * abs(dP)

    def landmark(self, x, pred, H, landmark_xy):
        (r, bearing), k = pred, x[self.index + 2]
        H = H.copy()
        H[0] *= k
        H[0, self.index + 2] = r
        return (k * r, bearing), H


class LandmarkYaw(StateBlock):
    """The landmark sensor's yaw error ``d`` about its stated mount: every bearing reads
    ``bearing - d``. A constant of the installation (no process noise); the map's
    landmarks observe it, as the beacon's heading offset observes the detector's yaw.
    """

    name, size = "landmark_yaw", 1

    def prior(self, est, x, P):
        P[self.index, self.index] = self.params.std**2

    def landmark(self, x, pred, H, landmark_xy):
        (r, bearing), d = pred, x[self.index]
        H = H.copy()
        H[1, self.index] = -1.0
        return (r, _wrap(bearing - d)), H


class BeaconError(StateBlock):
    """Six beacon-error states: slow errors (ex, ey, etheta) and offsets (ox, oy, otheta).

    The slow errors are first-order Gauss-Markov in distance travelled,
    ``phi = exp(-|dP| / corr_length_m)``, with a spread that follows the sensor: each
    fix's reported variance (or the filter's :class:`BeaconNoise`) times
    ``1 - white_frac``; when the spread changes, the error state is rescaled with it (a
    scaled Gauss-Markov process).
    The offsets are the frame's tilt or mis-survey and the detector's yaw in its housing:
    the heading offset is the in-filter alternative to
    :func:`~indoorloc.fusion.ekf.calibrate_mount_yaw`.
    """

    name, size = "beacon_error", 6

    def prior(self, est, x, P):
        e, i = self.params, self.index
        sxy, sth = est.params.beacon.std(*sensor_xy(x, est.beacon_mount))
        slow = math.sqrt(1.0 - e.white_frac)
        self.slow_std = (slow * sxy, slow * sth)
        P[i, i] = P[i + 1, i + 1] = self.slow_std[0] ** 2
        P[i + 2, i + 2] = self.slow_std[1] ** 2
        P[i + 3, i + 3] = P[i + 4, i + 4] = e.offset_xy_std_m**2
        P[i + 5, i + 5] = e.theta_offset_std_rad**2

    def predict(self, x, x_new, F, Q, dt, dP, w, gyro, g_th):
        e, i = self.params, self.index
        phi = math.exp(-abs(dP) / e.corr_length_m)
        sxy, sth = self.slow_std
        F[i, i] = F[i + 1, i + 1] = F[i + 2, i + 2] = phi
        x_new[i : i + 3] *= phi
        Q[i, i] = Q[i + 1, i + 1] = sxy**2 * (1.0 - phi * phi)
        Q[i + 2, i + 2] = sth**2 * (1.0 - phi * phi)
        Q[i + 3, i + 3] = Q[i + 4, i + 4] = Q[i + 5, i + 5] = e.offset_rw_var_s * dt

    def beacon(self, x, pred, H):
        i = self.index
        ex, ey, eth, ox, oy, oth = x[i : i + 6]
        H = H.copy()
        H[:, i : i + 3] = H[:, i + 3 : i + 6] = np.eye(3)
        px, py, pth = pred
        return (px + ex + ox, py + ey + oy, _wrap(pth + eth + oth)), H

    def before_beacon(self, est, d):
        """Split the fix's variance: the slow part rescales the error states, the
        white part (``white_frac``) is the update's R."""
        e = self.params
        xy = sensor_xy(est.kf.x, est.beacon_mount)
        vx, vy, vth = beacon_variances(est.params.beacon, *xy, d)
        vxy = 0.5 * (vx + vy)
        slow = 1.0 - e.white_frac
        self._rescale(est, math.sqrt(slow * vxy), math.sqrt(slow * vth))
        w = e.white_frac
        return {**d, "var_x": w * vxy, "var_y": w * vxy, "var_theta": w * vth}

    def _rescale(self, est, sxy: float, sth: float) -> None:
        """The slow error's spread changed: rescale its states (x and the rows of P)."""
        i, (oxy, oth) = self.index, self.slow_std
        r = np.ones(est.n_state)
        r[i : i + 2] = sxy / oxy if oxy > 0 else 1.0
        r[i + 2] = sth / oth if oth > 0 else 1.0
        est.kf.x = est.kf.x * r
        est.kf.P = est.kf.P * np.outer(r, r)
        self.slow_std = (sxy, sth)


class BeaconGeometry(StateBlock):
    """Northstar's frame errors that grow with distance: scale ``s`` and gradient ``g``.

    The detector finds each spot's direction in its image and turns it into a position
    with the nominal height of the ceiling above it (:mod:`indoorloc.sensors.northstar`).
    A spot ``k`` whose true height above the detector is ``h_k``, ``h / h_k = 1 + d_k``,
    puts the detector's offset from it at ``(1 + d_k)`` times the truth. The mean of the
    two stretches every position from the projector by ``1 + s``,
    ``s = (d_1 + d_2) / 2``; their difference turns the line between the spots, whose
    direction is the reported heading, by ``g y`` at ``y`` across the spots' axis
    (``g = (d_2 - d_1) / D``, ``D`` the spot separation); the fix's position, computed
    in the turned axes, turns with it, and the midpoint of the two misjudged spots
    moves by ``g D^2 / 4`` along the axis:

        z_xy = (1 + s) R(g p_y) p_xy - (g D^2 / 4, 0),   z_theta = p_theta + g p_y   (B1)

    with ``p`` the fix that the filter's other states predict (room frame). Independent
    spot errors of std ``sigma_h`` (:attr:`BeaconGeometryParams.spot_height_std_m`) at a
    height ``h`` above the detector give the priors

        std(s) = sigma_h / (h sqrt 2),        std(g) = sqrt(2) sigma_h / (h D).      (B2)

    Constants of the installation: no process noise. The scale is not observable
    against a wheel scale that is also unknown (both stretch the track alike): its
    prior is what bounds it.
    """

    name, size = "beacon_geometry", 2

    def prior(self, est, x, P):
        i = self.index
        _, self.spot_separation_m = self.params.geometry(est.meta)
        scale_std, gradient_std = self.params.priors(est.meta)
        P[i, i] = scale_std**2
        P[i + 1, i + 1] = gradient_std**2

    def beacon(self, x, pred, H):
        i = self.index
        s, g = x[i], x[i + 1]
        px, py, pth = pred
        k, e = 1.0 + s, g * py
        ce, se = math.cos(e), math.sin(e)
        rx, ry = px * ce - py * se, px * se + py * ce  # R(e) p
        shift = 0.25 * self.spot_separation_m**2  # d(x offset)/dg of Eq. B1
        J = np.array(
            [
                [k * ce, -k * (se + g * ry), 0.0],
                [k * se, k * (ce + g * rx), 0.0],
                [0.0, g, 1.0],
            ]
        )  # d(z)/d(px, py, ptheta)
        H = J @ H
        H[:, i] = (rx, ry, 0.0)
        H[:, i + 1] = (-k * ry * py - shift, k * rx * py, py)
        return (k * rx - g * shift, k * ry, _wrap(pth + e)), H


BLOCKS = {
    "gyro_scale": (GyroScale, GyroScaleParams),
    "odometry_scales": (OdometryScales, OdometryScaleParams),
    "landmark_yaw": (LandmarkYaw, LandmarkYawParams),
    "beacon_error": (BeaconError, BeaconErrorParams),
    "beacon_geometry": (BeaconGeometry, BeaconGeometryParams),
}
"""Every block by name, with its settings' type, in the order they sit in the state."""


def make_blocks(blocks) -> tuple[StateBlock, ...]:
    """Fresh blocks from names or settings (in any order), in the state's order.

    A :class:`StateBlock` instance (a block of one's own) is taken as it is, after the
    named ones; it serves one filter (the filter sets its ``index``).
    """
    by_type = {params: name for name, (_, params) in BLOCKS.items()}
    chosen, own = {}, []
    for b in blocks:
        if isinstance(b, StateBlock):
            own.append(b)
            continue
        name = b if isinstance(b, str) else by_type.get(type(b))
        if name not in BLOCKS:
            raise ValueError(f"EKF: no state block {b!r}; known: {', '.join(BLOCKS)}")
        if name in chosen:
            raise ValueError(f"EKF: state block {name!r} given twice")
        chosen[name] = BLOCKS[name][1]() if isinstance(b, str) else b
    return (*(BLOCKS[n][0](chosen[n]) for n in BLOCKS if n in chosen), *own)
