"""Motion input: ``wheels`` or ``odometry`` messages as calibrated wheel travel.

Every estimator reads the robot's motion through one :class:`MotionInput`, so that
ticks become travel in one place (thesis Eq. 1-2 with the ``[calibration]`` wheel
scales c_L, c_R of UMBmark, and Eq. 8's epsilon for the turn) and every estimator
meets gaps and repeated stamps the same way.

A wheel-speed or body-velocity sample at ``t_k`` is the mean over the interval
``(t_{k-1}, t_k]`` that ends at it (what a speed from encoder counts is); the first
interval starts at the start time. Cumulative ticks need a previous count, so the
first ticks sample only sets the reference. Two views of the same input:

* **per interval** (:meth:`MotionInput.wheels`, :meth:`MotionInput.odometry` return
  ``(dt_s, du_left_m, du_right_m)``): for methods that move once per motion sample
  (dead reckoning, gyrodometry, methods 1 and 2);
* **per step** (:meth:`MotionInput.step`): for filters that predict at every message
  of any stream (EKF, UKF, PF, the batch EKF). Between motion samples the speeds of
  the last one are held, for at most ``wheel_timeout_s`` (:data:`WHEEL_TIMEOUT_S`),
  after which the robot is taken to move no further (as a gyro sample older than the
  gyro's timeout is no longer used). A sample that ends an interval longer than the
  timeout (a gap in the stream) carries the whole interval's travel: what the steps
  since the previous sample did not yet apply is applied by the next step, so the
  travel over a gap equals the counts, whatever the held speeds made of it. Where in
  the gap the robot moved is unknown to an online filter; the end of the gap is not.
  Meanwhile the filter's pose is not predicted to the time of an absolute fix (a beacon
  fix, a landmark sighting), so such a fix is not applied while the input is
  :attr:`~MotionInput.stale`: it would pull the pose part of the way, and the counts
  that end the gap would then move it the whole way again.

A sample stamped like the one before it covers no time: a speed's sample replaces the
held speeds; a count is not used, and the reference stays at the earlier count, so its
travel counts in the next interval instead of being lost.

The arithmetic is elementwise, so the same object serves the batch EKF, whose
messages carry arrays of M runs that share their time stamps.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ..estimators.odometry import wheel_velocities
from ..robot import DiffDriveParams

if TYPE_CHECKING:
    from .odometry import Calibration

__all__ = ["STATIONARY_SPEED_M_S", "WHEEL_TIMEOUT_S", "MotionInput", "Samples"]

WHEEL_TIMEOUT_S = 0.5
"""Hold a motion sample's speeds this long at most (the gyro's timeout, 5 samples at
10 Hz); a real log's longest ordinary spacing (MRCLAM's odometry, 69 Hz, with gaps of
up to 1 s) exceeds it only in its gaps."""

STATIONARY_SPEED_M_S = 1e-3
"""Both wheels slower than this (or no tick) counts as standing still."""


class MotionInput:
    """Calibrated wheel travel from ``wheels`` or ``odometry`` messages.

    Only one motion stream is used: ``wheels`` when the log has it (``available``),
    otherwise whichever of the two arrives first.

    Parameters
    ----------
    robot : DiffDriveParams
        Nominal wheels (metres per tick, wheelbase).
    calibration : Calibration or None
        ``c_left``, ``c_right`` scale each wheel's travel, ``epsilon`` the wheelbase
        (None: the identity).
    available : frozenset of str or None
        Streams the log holds.
    wheel_timeout_s : float
        Longest hold of a sample's speeds between samples (:data:`WHEEL_TIMEOUT_S`).
    stationary_speed_m_s : float
        Wheel speeds below this count as standing still.
    """

    def __init__(
        self,
        robot: DiffDriveParams,
        calibration: Calibration | None = None,
        available: frozenset[str] | None = None,
        wheel_timeout_s: float = WHEEL_TIMEOUT_S,
        stationary_speed_m_s: float = STATIONARY_SPEED_M_S,
    ):
        if not wheel_timeout_s > 0:
            raise ValueError(f"wheel_timeout_s must be positive, found {wheel_timeout_s!r}")
        if calibration is None:
            from .odometry import IDENTITY as calibration  # odometry.py imports this module
        self.robot = robot
        self.calibration = calibration
        self.wheel_timeout_s = float(wheel_timeout_s)
        self.stationary_speed_m_s = float(stationary_speed_m_s)
        self.stream: str | None = "wheels" if available and "wheels" in available else None
        self.wheelbase_m = robot.wheelbase_m * calibration.epsilon
        """Effective wheelbase D epsilon of Eq. 8."""
        self.reset(0.0)

    def reset(self, t_s: float) -> None:
        """Start at ``t_s``: no reference count, speeds zero, not known to stand still."""
        self._set_sample_time(t_s)
        self._t_step = t_s
        self._ticks = None
        self.v_m_s = self.w_rad_s = self.abs_speed_m_s = 0.0
        self.still = False
        self._v_l = self._v_r = 0.0
        self._pending = None  # a gap's travel not yet applied

    def _set_sample_time(self, t_s: float) -> None:
        self.t_sample_s = t_s
        """End of the last motion interval (the start time before any sample)."""
        self.hold_until_s = t_s + self.wheel_timeout_s
        """Until when the last sample's speeds are held (then the input is stale)."""

    def _claim(self, stream: str) -> bool:
        if self.stream is None:
            self.stream = stream
        return self.stream == stream

    # --- per interval ----------------------------------------------------------------
    def wheels(self, t_s: float, data: dict):
        """``(dt_s, du_left_m, du_right_m)`` for the interval ending at ``t_s``, or None.

        None for the other motion stream, for the first count (a reference only) and
        for a count stamped like the one before it (its travel joins the next interval).
        """
        if self.stream != "wheels" and not self._claim("wheels"):
            return None
        dt = t_s - self.t_sample_s
        prev = self._ticks
        if "ticks_left" in data and "ticks_right" in data:
            if prev is None or dt <= 0.0:
                if prev is None:
                    self._ticks = (data["ticks_left"], data["ticks_right"])
                    self._set_sample_time(t_s)
                return None
            self._ticks = (data["ticks_left"], data["ticks_right"])
        vl, vr, du_l, du_r, still = self._wheel_sample(data, dt, prev)
        self._hold(t_s, dt, vl, vr, du_l, du_r, still)
        return dt, du_l, du_r

    def _wheel_sample(self, data, dt, prev):
        """Calibrated wheel speeds, travel and standstill of a wheels sample ending an
        interval ``dt`` (``prev``: the previous counts). Elementwise: one sample, or a
        run of them (:meth:`run`)."""
        cal = self.calibration
        if "ticks_left" in data and "ticks_right" in data:
            tl, tr = data["ticks_left"], data["ticks_right"]
            dl = (tl - prev[0]) * self.robot.metres_per_tick_left
            dr = (tr - prev[1]) * self.robot.metres_per_tick_right
            vl, vr = dl / dt * cal.c_left, dr / dt * cal.c_right
            du_l, du_r = dl * cal.c_left, dr * cal.c_right
            still = (tl == prev[0]) & (tr == prev[1])
        elif "v_left" in data and "v_right" in data:
            vl, vr = data["v_left"], data["v_right"]
            s = self.stationary_speed_m_s
            still = (abs(vl) < s) & (abs(vr) < s)
            du_l, du_r = vl * dt * cal.c_left, vr * dt * cal.c_right
            vl, vr = vl * cal.c_left, vr * cal.c_right
        else:
            raise ValueError(
                "wheels.csv: needs ticks_left and ticks_right, or v_left and v_right; "
                f"found {', '.join(k for k in data if k != 't')}"
            )
        return vl, vr, du_l, du_r, still

    def odometry(self, t_s: float, data: dict):
        """As :meth:`wheels`, from body velocity: the robot's own wheel speeds recovered.

        The robot computed ``omega`` with its nominal wheelbase, so that is the one
        used to split ``v`` back into wheel speeds before the corrections apply.
        """
        if self.stream != "odometry" and not self._claim("odometry"):
            return None
        dt = t_s - self.t_sample_s
        vl, vr, du_l, du_r, still = self._odometry_sample(data, dt)
        self._hold(t_s, dt, vl, vr, du_l, du_r, still)
        return dt, du_l, du_r

    def _odometry_sample(self, data, dt):
        """:meth:`_wheel_sample` for a body-velocity sample (elementwise too)."""
        cal = self.calibration
        vl, vr = wheel_velocities(data["v"], data["omega"], self.robot.wheelbase_m)
        vl, vr = vl * cal.c_left, vr * cal.c_right
        s = self.stationary_speed_m_s
        still = (abs(0.5 * (vl + vr)) < s) & (abs((vr - vl) / cal.epsilon) < s)
        return vl, vr, vl * dt, vr * dt, still

    def travel(self, du_left_m, du_right_m):
        """Eq. 2: travel of the axle centre."""
        return 0.5 * (du_left_m + du_right_m)

    def turn(self, du_left_m, du_right_m):
        """Eq. 2 with Eq. 8: turn of the axle centre."""
        return (du_right_m - du_left_m) / self.wheelbase_m

    # --- per step ----------------------------------------------------------------------
    def _hold(self, t_s, dt, vl, vr, du_l, du_r, still) -> None:
        """Hold a sample's (calibrated) wheel speeds; after a gap, queue what is owed."""
        if dt > self.wheel_timeout_s:
            # the steps since the last sample held its speeds up to the timeout; the step
            # to t_s will move at the new ones; the rest of the interval's travel is owed
            held = max(0.0, min(self._t_step, self.hold_until_s) - self.t_sample_s)
            step_dt = max(0.0, t_s - self._t_step)
            owed_l = du_l - self._v_l * held - vl * step_dt
            owed_r = du_r - self._v_r * held - vr * step_dt
            if self._pending is not None:  # an earlier gap's, not yet stepped
                owed_l, owed_r = owed_l + self._pending[0], owed_r + self._pending[1]
            self._pending = (owed_l, owed_r)
        self.t_sample_s, self.hold_until_s = t_s, t_s + self.wheel_timeout_s
        self._v_l, self._v_r = vl, vr
        self.v_m_s, self.w_rad_s, self.abs_speed_m_s = self._speeds(vl, vr)
        self.still = still

    def _speeds(self, vl, vr):
        """(travel speed, yaw rate, mean absolute wheel speed) of wheel speeds (Eq. 2, 8)."""
        return 0.5 * (vl + vr), (vr - vl) / self.wheelbase_m, 0.5 * (abs(vl) + abs(vr))

    @property
    def stale(self) -> bool:
        """Whether the last step ended past the timeout since the last motion sample."""
        return self._t_step > self.hold_until_s

    def is_still(self, t_s: float):
        """Whether the robot is known to stand still at ``t_s`` (not after a timeout)."""
        return self.still if t_s <= self.hold_until_s else False

    def step(self, t_s: float):
        """Motion from the last step to ``t_s``, or None when no time passed.

        Returns
        -------
        dt_s : float
        d_travel_m : float or ndarray
            Travel of the axle centre.
        w_rad_s : float or ndarray
            The wheels' yaw rate over the step (Eq. 8).
        abs_travel_m : float or ndarray
            Mean of the two wheels' absolute travel (turning on the spot counts).
        still : bool or ndarray
            Known to stand still (no turn).
        """
        dt = t_s - self._t_step
        if dt <= 0.0:
            return None
        if t_s <= self.hold_until_s and self._pending is None:  # the ordinary case
            self._t_step = t_s
            return dt, self.v_m_s * dt, self.w_rad_s, self.abs_speed_m_s * dt, self.still
        held = min(dt, max(0.0, self.hold_until_s - self._t_step))
        self._t_step = t_s
        du_l, du_r = self._v_l * held, self._v_r * held
        if self._pending is not None:
            du_l, du_r = du_l + self._pending[0], du_r + self._pending[1]
            self._pending = None
        still = self.still if held >= dt else False
        return (
            dt,
            0.5 * (du_l + du_r),
            (du_r - du_l) / (self.wheelbase_m * dt),
            0.5 * (abs(du_l) + abs(du_r)),
            still,
        )

    # --- runs of samples ---------------------------------------------------------------
    def samples(self, stream: str, data: dict) -> Samples:
        """Every sample of a motion stream (columns ``data``, with ``t``) as :meth:`wheels`
        or :meth:`odometry` reads it after the sample before it, in one pass over
        arrays: the per-sample view that :meth:`run` steps through."""
        t = np.array(data["t"], dtype=float)  # a writable copy: one signature for the kernels
        dt = np.diff(t, prepend=np.nan)
        odd = ~(dt <= self.wheel_timeout_s)  # a gap (or the first sample)
        ticks = None
        with np.errstate(divide="ignore", invalid="ignore"):
            if stream == "odometry":
                sample = self._odometry_sample(data, dt)
            elif "ticks_left" in data and "ticks_right" in data:
                tl, tr = data["ticks_left"], data["ticks_right"]
                ticks = (tl.tolist(), tr.tolist())
                prev = (np.r_[tl[:1], tl[:-1]], np.r_[tr[:1], tr[:-1]])
                sample = self._wheel_sample(data, dt, prev)
                odd |= ~(dt > 0.0)  # a count stamped like the one before: not used
            else:
                sample = self._wheel_sample(data, dt, None)
            vl, vr, du_l, du_r, still = sample  # a sample left to wheels() may be inf here
            v, w, a = self._speeds(vl, vr)
        odd_at = np.flatnonzero(odd)
        next_odd = np.searchsorted(odd_at, np.arange(len(t)))  # first odd sample from each
        next_odd = np.r_[odd_at, len(t)][next_odd]
        return Samples(stream, t, t.tolist(), dt.tolist(), vl, vr, du_l, du_r, still, v, w, a,
                       ticks, next_odd.tolist())  # fmt: skip

    def run(self, s: Samples, first: int, end: int):
        """The steps of samples ``first`` to ``end`` - 1 of ``s`` (:meth:`samples`), each
        sample followed by a step to its time: what :meth:`wheels` or :meth:`odometry`
        then :meth:`step` would give sample by sample, for as many leading samples as
        are ordinary (the stream already read, the sample before read as such, nothing
        owed, no gap longer than the timeout, a count later than the one before).

        Returns ``(n, steps)``: the number of samples taken, and for them the arrays
        (dt_s, d_travel_m, w_rad_s, abs_travel_m, still, stepped), ``stepped`` False
        where no time passed since the last step (no step: the other entries are 0).
        The state is left as after the n-th sample's step.
        """
        before = first - 1
        if (
            self.stream != s.stream
            or self._pending is not None
            or before < 0
            or self.t_sample_s != s.t_list[before]
            or (s.ticks is not None and self._ticks != (s.ticks[0][before], s.ticks[1][before]))
        ):
            return 0, None
        end = min(end, s.next_odd[first])
        if end <= first:
            return 0, None
        t_s = s.t[first:end]
        t_step = np.empty(end - first)  # the last step's time before each sample
        t_step[0] = self._t_step
        t_step[1:] = t_s[:-1]
        np.maximum.accumulate(t_step, out=t_step)
        dt_step = t_s - t_step
        stepped = dt_step > 0.0
        dt_step[~stepped] = 0.0
        last = end - 1
        if s.ticks is not None:
            self._ticks = (s.ticks[0][last], s.ticks[1][last])
        self._hold(s.t_list[last], s.dt_list[last], float(s.vl[last]), float(s.vr[last]),
                   float(s.du_l[last]), float(s.du_r[last]), bool(s.still[last]))  # fmt: skip
        self._t_step = max(float(t_step[-1]), s.t_list[last])
        k = slice(first, end)
        travel, turn, wheels = s.v[k] * dt_step, s.w[k], s.abs_speed[k] * dt_step
        return end - first, (dt_step, travel, turn, wheels, s.still[k], stepped)


class Samples(NamedTuple):
    """A motion stream's samples as :meth:`MotionInput.samples` reads them (arrays, and
    lists of the floats :meth:`MotionInput.run` reads one at a time)."""

    stream: str
    t: np.ndarray
    t_list: list
    dt_list: list
    vl: np.ndarray
    vr: np.ndarray
    du_l: np.ndarray
    du_r: np.ndarray
    still: np.ndarray
    v: np.ndarray
    w: np.ndarray
    abs_speed: np.ndarray
    ticks: tuple | None
    """(left, right) counts as lists, for a wheels stream of counts."""
    next_odd: list
    """For each sample, the first sample from it on that :meth:`MotionInput.run` leaves
    to the per-sample methods."""
