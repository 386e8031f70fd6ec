"""The EKF itself: prediction, the zero-rate update, beacon and landmark updates.

The filter of :mod:`indoorloc.fusion.ekf` (its docstring gives the model). One class:
configuration switches on its state blocks (:mod:`~indoorloc.fusion.ekf.options`); the
registered methods are presets of it (:mod:`~indoorloc.fusion.ekf.presets`).

Two ways to run the same equations, by configuration:

* the array path: the state vector and P as arrays, every prediction and update a
  compiled kernel (:mod:`~indoorloc.fusion.ekf.kernels`), and a run of motion messages
  between two other messages one kernel call (:meth:`EKF.runs`);
* ``dense=True``: the reference, through ``filterpy.kalman.ExtendedKalmanFilter`` with
  the model functions of :mod:`~indoorloc.fusion.ekf.models` (:func:`unicycle_step`,
  :func:`process_noise`) and the blocks' own hooks. A block of one's own (a
  :class:`~indoorloc.fusion.ekf.options.StateBlock` the kernels do not know) runs this
  way too. The tests check that both agree; the speed benchmark compares them.
"""

from __future__ import annotations

import bisect
import functools
import math
import warnings
from collections import deque
from dataclasses import replace

import numpy as np
import pandas as pd
from scipy.stats import chi2

from ...geometry import wrap_angle
from ...logs.sensors import sensor_mount, sensor_param
from ..base import LATE_TOLERANCE_S, MOTION, Estimator
from ..motion_input import MotionInput
from ..noise import beacon_variances, landmark_variances, resolve
from ..odometry import Calibration
from ..params import keep_given
from . import kernels
from .kernels import KERNEL_BLOCKS, heading_input, model_config
from .models import (
    _landmark_map,
    _wrap,
    beacon_model,
    landmark_model,
    process_noise,
    sensor_xy,
    unicycle_step,
)
from .options import BLOCKS, EKFParams, make_blocks

__all__ = [
    "EKF",
]


def _calibration(meta: dict, robot) -> dict:
    """The log's ``[calibration]`` table (thesis Sec. 4.2-4.3, UMBmark) with defaults.

    Wheel travel scales by c_left / c_right, the wheelbase by epsilon (Eq. 8), in the
    motion input; the gyro is divided by its scale, so the bias state starts from
    bias / scale (Eq. 10). ``table`` is the :class:`~indoorloc.fusion.odometry.Calibration`
    the motion input reads.
    """
    cal = Calibration.from_meta(meta)
    return {
        "table": cal,
        "c_left": cal.c_left,
        "c_right": cal.c_right,
        "epsilon": cal.epsilon,
        "wheelbase_m": robot.wheelbase_m * cal.epsilon,
        "gyro_scale": cal.gyro_scale,
        "gyro_bias_rad_s": cal.gyro_bias_rad_s / cal.gyro_scale,
    }


def motion_input(est, params: EKFParams) -> MotionInput:
    """The motion input of a filter ``est`` (robot, calibration, streams) at ``params``."""
    return MotionInput(
        est.robot,
        est.calibration["table"],
        est.streams_available,
        params.wheel_timeout_s,
        params.stationary_speed_m_s,
    )


def _diag3(a: float, b: float, c: float) -> np.ndarray:
    return np.array([[a, 0.0, 0.0], [0.0, b, 0.0], [0.0, 0.0, c]])


def _chi2_gates(prob: float) -> dict[int, float]:
    return {k: float(chi2.ppf(prob, k)) for k in (1, 2, 3)}


def _pad(H: np.ndarray, n: int) -> np.ndarray:
    """H with zero columns for the trailing states it leaves out, to ``n`` columns."""
    if H.shape[1] == n:
        return H
    Hn = np.zeros((len(H), n))
    Hn[:, : H.shape[1]] = H
    return Hn


class _ArrayState:
    """What the array path keeps of a filter: state ``x``, covariance ``P`` and the last
    step's Jacobian ``F`` (the attributes of filterpy's filter that the kernels use)."""

    def __init__(self, n: int):
        self.x, self.P, self.F = np.zeros(n), np.eye(n), np.eye(n)


@functools.cache
def _state_passing_ekf() -> type:
    """filterpy's EKF with a non-linear mean: ``predict(u)`` sets x to ``u`` = f(x).
    Imported here, not with the module: only the reference path needs filterpy."""
    from filterpy.kalman import ExtendedKalmanFilter

    class StatePassingEKF(ExtendedKalmanFilter):
        def predict_x(self, u=0):
            self.x = u

    return StatePassingEKF


class EKF(Estimator):
    """Extended Kalman filter on (x, y, theta, gyro bias) and the state blocks configured.

    See :mod:`indoorloc.fusion.ekf` for the model. The filter runs on compiled kernels
    over the state vector and P (:mod:`~indoorloc.fusion.ekf.kernels`); with
    ``dense=True`` through ``filterpy.kalman.ExtendedKalmanFilter`` (the same equations:
    the tests check that the two agree, and the speed benchmark compares them).

    Parameters
    ----------
    robot, meta
        As for every :class:`~indoorloc.fusion.base.Estimator`; sensor mounts from meta.
    params : EKFParams
        Noise and gating settings.
    landmarks : mapping id -> (x_m, y_m), or a DataFrame with landmark_id, x, y
        The map for ``landmark_obs`` messages (``landmarks.csv``).
    blocks : sequence of block names or block settings
        State blocks to carry (:mod:`~indoorloc.fusion.ekf.options`): ``"gyro_scale"``,
        ``"odometry_scales"``, ``"beacon_error"``, or their settings
        (:class:`GyroScaleParams`, ...).
    dense : bool
        Run through filterpy (the reference), with or without blocks.
    """

    n_state = 4
    requires_streams = (MOTION,)
    uses_landmark_map = True
    """:func:`~indoorloc.fusion.base.make` passes a log's landmarks.csv as ``landmarks``."""
    stream_order = ("odometry", "wheels", "gyro", "beacon", "landmark_obs")
    """At one instant: the wheels close their interval before the gyro sample opens the next."""
    _runs_as: type
    """The class whose steps the run kernel reproduces (:meth:`run_stream`): a subclass
    that replaces one (the marker-map EKF) is replayed message by message."""

    def __init__(
        self,
        robot=None,
        meta=None,
        params: EKFParams | None = None,
        landmarks=None,
        *,
        blocks=(),
        dense: bool = False,
    ):
        super().__init__(robot, meta)
        p = params or EKFParams()
        if (self.meta.get("source") or {}).get("odometry_is_commands"):
            # commanded velocities, not wheel measurements: the looser motion noise
            p = keep_given(
                p,
                replace(
                    p,
                    travel_var_m2_per_m=p.command_travel_var_m2_per_m,
                    lateral_var_m2_per_m=p.command_lateral_var_m2_per_m,
                    wheel_heading_var_rad2_per_m=p.command_heading_var_rad2_per_m,
                    wheel_heading_var_rad2_per_rad=p.command_heading_var_rad2_per_rad,
                ),
            )
        self.params = resolve(self.meta, p)  # the log's stated noise wins, --param over it
        self.landmarks = _landmark_map(landmarks)
        self.beacon_mount = sensor_mount(self.meta, "beacon")
        self.calibration = _calibration(self.meta, self.robot)
        lat = self.params.beacon_latency_s
        self.beacon_latency_s = (
            sensor_param(self.meta, "beacon", "latency_s", 0.0) if lat is None else lat
        )
        self.landmark_mount = sensor_mount(self.meta, "landmark_obs")
        self._gates = _chi2_gates(self.params.gate_prob)
        self.recorded: list | None = None
        """Set to a list, every prediction step is recorded in it (for the smoother,
        :mod:`~indoorloc.fusion.smoother`): chunks of (t_s, (x before, x after),
        (P before, P after), F), the step's end time and its state and Jacobian."""
        self.nis_log: list[tuple[float, str, float, int, bool]] = []
        """(t_s, stream, NIS, dof, accepted) of every gated update."""
        self.flips = 0
        self.resets = 0
        self.blocks = make_blocks(blocks)
        self.dense = True
        """The state is a vector (``kf.x``, ``kf.P``, the step's Jacobian ``kf.F``): what
        the smoother reads (:mod:`~indoorloc.fusion.smoother`)."""
        known = {cls for cls, _ in BLOCKS.values()}
        self.filterpy = bool(dense) or any(
            type(b) not in known or b.name not in KERNEL_BLOCKS for b in self.blocks
        )
        """Whether the linear algebra runs through filterpy (the reference, and the way
        for a block of one's own, whose equations the kernels do not hold)."""
        self.n_state = 4
        for b in self.blocks:
            b.index, self.n_state = self.n_state, self.n_state + b.size
        self._block = {b.name: b for b in self.blocks}
        if not hasattr(self, "kf"):  # a subclass may bring its own (the UKF's)
            self.kf = self._new_filter(self.n_state)

    def _new_filter(self, n: int):
        """The object holding x, P and F for ``n`` states: filterpy's EKF on the
        reference path, else a plain holder (no filterpy import)."""
        if not self.filterpy:
            return _ArrayState(n)
        kf = _state_passing_ekf()(n, 1)
        kf.x = np.zeros(n)
        return kf

    # --- lifecycle ---------------------------------------------------------------------
    def start(self, t_s: float, pose0, cov0=None) -> None:
        p = self.params
        x, y, th = (float(v) for v in pose0)
        x0 = [x, y, _wrap(th), self.calibration["gyro_bias_rad_s"]]
        P = np.diag(
            [
                p.initial_xy_std_m**2,
                p.initial_xy_std_m**2,
                p.initial_theta_std_rad**2,
                p.initial_bias_std_rad_s**2,
            ]
        )
        if cov0 is not None:
            P[:3, :3] = np.asarray(cov0, dtype=float)
        self._start_state(x0, P)
        self.t_s = float(t_s)
        self._t_pred = float(t_s)
        self.motion = motion_input(self, p)
        self.motion.reset(self.t_s)
        self._w_gyro = math.nan  # the last gyro sample's rate (NaN: none yet)
        self._t_gyro = -math.inf
        self._rejects = 0
        self._travel_m = 0.0  # wheels' mean absolute travel since start (min_fix_travel_m)
        self._travel_at_fix: float | None = None
        self.fixes_skipped = 0
        self.fixes_stale = 0
        # dead-reckoned track (t, x, y, theta) for delayed fixes; kept only with a latency
        self._odo = np.array([float(t_s), x, y, _wrap(th)])
        self._track: deque | None = (
            deque([tuple(self._odo.tolist())], maxlen=512) if self.beacon_latency_s > 0 else None
        )
        self.nis_log.clear()
        self.flips = self.resets = 0
        n = self.n_state  # the kernels' scratch arrays, reused
        self._F, self._Q, self._A = np.eye(n), np.zeros((n, n)), np.empty((n, n))
        self.kf.F = self._F
        self._cfg = model_config(self.params, self.blocks)
        self._weights = self._sigma_weights()

    def _sigma_weights(self) -> np.ndarray:
        """Sigma-point weights for the run kernel (:func:`kernels.advance_run`): none,
        the EKF linearises."""
        return np.empty((3, 0))

    @property
    def pose(self) -> np.ndarray:
        return np.array(self._x[:3])

    @property
    def state(self) -> np.ndarray:
        return np.array(self._x)

    @property
    def gyro_bias_rad_s(self) -> float:
        return self._x[3]

    @property
    def P(self) -> np.ndarray:
        """Full state covariance (n_state, n_state)."""
        return self.kf.P.copy()

    @property
    def cov(self) -> np.ndarray:
        return self.P[:3, :3]

    def estimate_row(self) -> tuple[float, ...]:
        x = self._x
        (a, b, c), (_, d, e), (_, _, f) = self.kf.P[:3, :3].tolist()
        return (x[0], x[1], x[2], a, b, c, d, e, f)

    def _start_state(self, x4, P4) -> None:
        """The start state: pose and bias ``x4``, their covariance ``P4`` (4, 4), and each
        block's prior (no correlation between blocks at the start)."""
        x, P = np.zeros(self.n_state), np.zeros((self.n_state, self.n_state))
        x[:4], P[:4, :4] = x4, 0.5 * (P4 + P4.T)
        for b in self.blocks:
            b.prior(self, x, P)
        self.kf.x, self.kf.P = x, P
        self._x = list(x4)

    def _set_pose_state(self, x4, P) -> None:
        """Replace pose and bias by ``x4`` and the covariance by ``P`` (a reset)."""
        self.kf.x[:4] = x4
        self._x = list(x4)
        self._set_P(P)

    def _set_P(self, P: np.ndarray) -> None:
        """Replace the leading block of the state's covariance by ``P`` (symmetrised)."""
        full = np.array(self.kf.P, dtype=float)
        full[: len(P), : len(P)] = P
        self.kf.P = 0.5 * (full + full.T)

    def _theta_var(self) -> float:
        return float(self.kf.P[2, 2])

    def _block_state(self, name: str, k: int, default):
        b = self._block.get(name)
        return default if b is None else self.kf.x[b.index + k]

    @property
    def gyro_scale(self) -> float:
        """Gyro scale error ``s`` of Eq. 10 (0 without the ``gyro_scale`` block)."""
        return float(self._block_state("gyro_scale", 0, 0.0))

    @property
    def odometry_scales(self) -> tuple[float, float]:
        """(speed scale, yaw-rate scale) of the ``odometry_scales`` block (1 without it)."""
        return float(self._block_state("odometry_scales", 0, 1.0)), float(
            self._block_state("odometry_scales", 1, 1.0)
        )

    @property
    def range_scale(self) -> float:
        """The landmark sensor's range scale (1 without the ``odometry_scales`` block)."""
        return float(self._block_state("odometry_scales", 2, 1.0))

    @property
    def beacon_errors(self) -> np.ndarray:
        """Beacon errors (ex_m, ey_m, etheta_rad, ox_m, oy_m, otheta_rad) of the
        ``beacon_error`` block."""
        i = self._block["beacon_error"].index
        return self.kf.x[i : i + 6].copy()

    # --- motion ------------------------------------------------------------------------
    def on_odometry(self, t_s: float, d: dict):
        if self.motion.odometry(t_s, d) is None:
            return False
        self._advance(t_s)

    def on_wheels(self, t_s: float, d: dict):
        # the counts are the travel of the interval just ended: the step to t_s closes it
        if self.motion.wheels(t_s, d) is None:
            return False  # the first count is only a reference
        self._advance(t_s)

    def on_gyro(self, t_s: float, d: dict):
        self._advance(t_s)
        w = float(d["omega_z"]) / self.calibration["gyro_scale"]
        self._w_gyro, self._t_gyro = w, t_s
        m = self.motion
        if m.still and t_s <= m.hold_until_s:  # m.is_still(t_s), inline on the hot path
            self._zero_rate_update(t_s, w)

    def _advance(self, t_s: float) -> None:
        """Predict from the last prediction time to ``t_s`` with the held inputs."""
        step = self.motion.step(t_s)
        if step is None:
            return
        self._t_pred = t_s
        dt, dP, w_wheels, travel_m, still = step
        self._travel_m += travel_m
        bias = self._x[3]
        # flags as ints: numba types a Python bool on a slow path at every call
        gyro, w, q_th = heading_input(
            self._cfg, t_s, dt, dP, w_wheels, int(still), bias, self._w_gyro, self._t_gyro
        )
        if self._track is not None:
            kernels.dead_reckon(self._odo, t_s, dt, dP, w, int(gyro), bias)
            self._track.append(tuple(self._odo.tolist()))
        rec, kf = self.recorded, self.kf
        if rec is None:
            return self._predict(dt, dP, w, gyro, q_th)
        x0, P0 = kf.x.copy(), kf.P.copy()
        self._predict(dt, dP, w, gyro, q_th)
        rec.append(([t_s], [(x0, kf.x.copy())], [(P0, kf.P.copy())], [kf.F.copy()]))

    def _predict(self, dt: float, dP: float, w: float, gyro: bool, q_th: float) -> None:
        """P <- F P F^T + Q for the mid-point unicycle step and the blocks' dynamics
        (:func:`~indoorloc.fusion.ekf.kernels.predict`).

        Heading increment ``(w - b) dt`` when ``gyro`` (``w`` the raw gyro rate), else
        ``w dt`` (the wheels' yaw rate); ``q_th`` is its variance.
        """
        if self.filterpy:
            return self._predict_filterpy(dt, dP, w, gyro, q_th)
        kf = self.kf
        cfg = self._cfg
        kernels.predict(kf.x, kf.P, self._F, self._Q, self._A, cfg, dt, dP, w, int(gyro), q_th)
        self._x = kf.x[:4].tolist()

    # --- a run of motion messages in one call ------------------------------------------
    def run_stream(self, available: frozenset[str] | None = None) -> str | None:
        """The motion stream whose consecutive messages :meth:`runs` takes at once:
        the one the motion input reads (or will read of the streams ``available``, by
        default :attr:`streams_available`), on the array path, unless a subclass or a
        caller has replaced a step of the filter (the smoother and the factor graph
        record :meth:`_predict`), which the compiled run would not call."""
        if self.filterpy:
            return None
        cls = type(self)
        for name in ("process", "on_wheels", "on_odometry", "_advance", "_predict"):
            if name in self.__dict__ or getattr(cls, name) is not getattr(self._runs_as, name):
                return None
        claimed = getattr(getattr(self, "motion", None), "stream", None)  # once started
        if claimed is not None:
            return claimed
        available = available or self.streams_available or ()
        return next((s for s in MOTION if s in available), None)

    def runs(self, stream: str, data: dict):
        """A function ``run(first, end, message)`` applying messages ``first`` to
        ``end`` - 1 of ``stream`` (whose columns, with ``t``, are ``data``) as
        :meth:`process` would one at a time: the motion input's steps
        (:meth:`~indoorloc.fusion.motion_input.MotionInput.run`) and the predictions
        (:func:`~indoorloc.fusion.ekf.kernels.advance_run`) for each run in one call
        each. A message out of the ordinary (not finite, late, a gap, the first count)
        goes through :meth:`process`, built by ``message(k)``.

        ``run`` returns (used, rows): whether each message was used, and the estimate
        row (:meth:`estimate_row`) after each.
        """
        samples = self.motion.samples(stream, data)
        ok = np.ones(len(samples.t), dtype=bool)
        for col in data.values():
            if col.dtype.kind == "f":
                ok &= np.isfinite(col)
            elif col.dtype.kind not in "iub":
                ok[:] = False  # a non-numeric column: the per-message test
        bad_at = np.flatnonzero(~ok)
        next_bad = np.r_[bad_at, len(ok)][np.searchsorted(bad_at, np.arange(len(ok)))].tolist()
        t_list, kf = samples.t_list, self.kf

        def run(first: int, end: int, message) -> tuple:
            used = np.ones(end - first, dtype=bool)
            rows, track = np.empty((end - first, 9)), np.empty((end - first, 4))
            k = first
            while k < end:
                n = 0
                if t_list[k] >= self.t_s - LATE_TOLERANCE_S:
                    n, steps = self.motion.run(samples, k, min(end, next_bad[k]))
                if n:
                    a, b = k - first, k - first + n
                    dt, dP, w_wheels, travel, still, stepped = steps
                    rec = self._recording(n)
                    self._travel_m += kernels.advance_run(
                        kf.x, kf.P, self._F, self._Q, self._A, self._cfg, self._weights,
                        samples.t[k : k + n], dt, dP, w_wheels, travel, stepped, still,
                        self._w_gyro, self._t_gyro, self._odo, rows[a:b], track[a:b], *rec,
                    )  # fmt: skip
                    if self.recorded is not None:
                        t_run = samples.t[k : k + n][stepped]
                        self.recorded.append((t_run, *(r[stepped] for r in rec)))
                    self._x = kf.x[:4].tolist()
                    self._t_pred = self.motion._t_step
                    if self._track is not None:
                        self._track.extend(map(tuple, track[a:b][stepped].tolist()))
                    self.t_s = max(self.t_s, t_list[k + n - 1])
                    k += n
                if k < end:  # out of the ordinary: one message the usual way
                    used[k - first] = self.process(message(k))
                    rows[k - first] = self.estimate_row()
                    k += 1
            return used, rows

        return run

    def _recording(self, n: int) -> tuple:
        """Arrays for :func:`kernels.advance_run` to record n steps in (empty: none)."""
        m = n if self.recorded is not None else 0
        ns = self.n_state
        return np.empty((m, 2, ns)), np.empty((m, 2, ns, ns)), np.empty((m, ns, ns))

    def _predict_filterpy(self, dt: float, dP: float, w: float, gyro: bool, q_th: float) -> None:
        """:meth:`_predict` through filterpy: :func:`unicycle_step` (with the gyro scale
        as its fifth state when carried), :func:`process_noise`, each block's dynamics."""
        x, n = self.kf.x, self.n_state
        dP_in, w_in = dP, w
        for b in self.blocks:
            dP_in, w_in = b.motion(x, dP_in, w_in, gyro)
        scale = self._block.get("gyro_scale")
        nk = 5 if scale else 4  # the kinematic states
        tau = scale.params.time_constant_s if scale else None
        xk, Fk, gk = unicycle_step(x[:nk], dt, dP_in, w_in, gyro, tau)
        F, g_th, x_new = np.eye(n), np.zeros(n), x.copy()
        F[:nk, :nk], g_th[:nk], x_new[:nk] = Fk, gk, xk
        Q = process_noise(self.params, x, x_new, dt, dP_in, q_th, g_th)
        for b in self.blocks:
            b.predict(x, x_new, F, Q, dt, dP, w, gyro, g_th)
        self.kf.F, self.kf.Q = F, Q
        self.kf.predict(u=x_new)
        self._x = self.kf.x[:4].tolist()

    def _zero_rate_update(self, t_s: float, w_rad_s: float) -> None:
        """At standstill the gyro reads its bias: z = w, h(x) = b, H = e_3 (scalar update)."""
        H = np.zeros((1, 4))
        H[0, 3] = 1.0
        R = np.array([[self.params.gyro_sample_std_rad_s**2]])
        self._update(t_s, "gyro", np.array([w_rad_s - self.kf.x[3]]), H, R)

    # --- absolute updates ----------------------------------------------------------------
    def _fix_due(self) -> bool:
        """Whether the next beacon fix is applied: not while the motion input is stale
        (:attr:`~indoorloc.fusion.motion_input.MotionInput.stale`, counted in
        :attr:`fixes_stale`), and only as :attr:`EKFParams.min_fix_travel_m` lets it in."""
        if self.motion.stale:
            self.fixes_stale += 1
            return False
        last = self._travel_at_fix
        if last is None or self._rejects or self._travel_m - last >= self.params.min_fix_travel_m:
            return True
        self.fixes_skipped += 1
        return False

    def on_beacon(self, t_s: float, d: dict):
        self._advance(t_s)
        if not self._fix_due():
            return False
        for b in self.blocks:  # before the prediction: a block may rescale its states
            d = b.before_beacon(self, d)
        self._cfg = model_config(self.params, self.blocks)  # a rescaled block's spread
        p = self.params
        (px, py, pth), H = self._beacon_prediction()
        R = self._beacon_R(d, px, py)
        zx, zy, dth = self._delayed_fix_shift(t_s, float(d["x"]), float(d["y"]), pth)
        r_th, ambiguous = self._heading_residual(float(d["theta"]), pth - dth, R[2, 2])
        if ambiguous or not p.use_beacon_heading:
            ok = self._update(t_s, "beacon", np.array([zx - px, zy - py]), H[:2], R[:2, :2])
        else:
            ok = self._update(t_s, "beacon", np.array([zx - px, zy - py, r_th]), H, R)
        return self._fix_outcome(ok, zx, zy, float(d["theta"]), R)

    def _beacon_R(self, d: dict, px: float, py: float) -> np.ndarray:
        """R (3, 3) of a beacon fix (:func:`indoorloc.fusion.noise.beacon_variances`: the
        log's ``var_*`` columns, else :class:`BeaconNoise` at the predicted sensor position
        (px, py); times ``fix_var_factor``)."""
        p = self.params
        return _diag3(*beacon_variances(p.beacon, px, py, d, p.fix_var_factor))

    def _landmark_R(self, range_m: float) -> np.ndarray:
        """R (2, 2) of a landmark's range and bearing
        (:func:`indoorloc.fusion.noise.landmark_variances`), times ``fix_var_factor``."""
        p = self.params
        vr, vb = landmark_variances(p, range_m, p.fix_var_factor)
        return np.array([[vr, 0.0], [0.0, vb]])

    def _landmark_seen(self, t_s: float, d: dict):
        """The mapped position of the landmark a sighting names, advanced to ``t_s``;
        None (with a warning) when the map lacks it, while the motion input is stale,
        or when the sensor sits on it, where its bearing is undefined."""
        lm = self.landmarks.get(int(d["landmark_id"]))
        if lm is None:
            warnings.warn(
                f"{self.name}: landmark {int(d['landmark_id'])} at t={t_s!r} is not in the map",
                RuntimeWarning,
                stacklevel=4,
            )
            return None
        self._advance(t_s)
        if self.motion.stale:
            self.fixes_stale += 1
            return None
        sx, sy = sensor_xy(self._x, self.landmark_mount)
        return None if math.hypot(lm[0] - sx, lm[1] - sy) < 1e-3 else lm

    def _fix_outcome(self, ok: bool, zx: float, zy: float, z_th: float, R) -> bool:
        """Book-keeping after a beacon update: the run of gated-out fixes (a reset to
        the fix after :attr:`EKFParams.reacquire_after`), the travel at the last fix."""
        if ok:
            self._rejects = 0
            self._travel_at_fix = self._travel_m
            return True
        self._rejects += 1
        if self._rejects >= self.params.reacquire_after:
            self._reset_to_fix(zx, zy, z_th, R)
            self._travel_at_fix = self._travel_m
        return False

    def _beacon_prediction(self):
        """Predicted beacon reading (x, y, theta) and H, with the blocks' errors."""
        pred, H = beacon_model(self._x, self.beacon_mount)
        H = _pad(H, self.n_state)
        for b in self.blocks:
            pred, H = b.beacon(self.kf.x, pred, H)
        return pred, H

    def _delayed_fix_shift(self, t_s: float, zx: float, zy: float, pred_th: float):
        """Carry a fix taken ``beacon_latency_s`` ago forward to ``t_s``.

        The sensor has since moved by what dead reckoning says it moved (the track of
        prediction increments, free of update jumps); that motion, seen from the mounted
        sensor and turned by the predicted heading, is added to the fix. Returns the
        shifted (x, y) and the sensor's turn since the fix (to compare the fix's heading
        with the heading predicted *then*). An approximation to re-running the filter
        from the fix's time, exact for the mean when the increments are.
        """
        if self._track is None:
            return zx, zy, 0.0
        t_m = t_s - self.beacon_latency_s
        tr = self._track
        i = bisect.bisect_left(tr, (t_m,))
        a = tr[max(0, min(i, len(tr) - 1) - 1)] if i else tr[0]
        b = tr[min(i, len(tr) - 1)]
        f = 0.0 if b[0] <= a[0] else min(1.0, max(0.0, (t_m - a[0]) / (b[0] - a[0])))
        then = (a[1] + f * (b[1] - a[1]), a[2] + f * (b[2] - a[2]), a[3] + f * (b[3] - a[3]))
        _, nx, ny, nth = self._odo
        # base motion in the base frame at the fix, then as seen by the mounted sensor
        c, s = math.cos(then[2]), math.sin(then[2])
        bx = c * (nx - then[0]) + s * (ny - then[1])
        by = -s * (nx - then[0]) + c * (ny - then[1])
        dth = nth - then[2]
        mx, my, mt = self.beacon_mount
        cd, sd = math.cos(dth), math.sin(dth)
        sx, sy = bx + cd * mx - sd * my - mx, by + sd * mx + cd * my - my  # in base axes
        cm, sm = math.cos(-mt), math.sin(-mt)
        sx, sy = cm * sx - sm * sy, sm * sx + cm * sy  # in sensor axes
        th_m = pred_th - dth  # sensor heading at the fix
        c, s = math.cos(th_m), math.sin(th_m)
        return zx + c * sx - s * sy, zy + s * sx + c * sy, dth

    def _heading_residual(self, z_th: float, pred_th: float, r_th: float):
        """Residual of the heading hypothesis nearest the prediction, and whether it is ambiguous.

        Candidates: the reading, its reflection about :attr:`EKFParams.flip_axis_rad` and
        (optionally) its half turn. Ambiguous when a second candidate, distinct from the
        first by more than 3 sigma of the sensor, is also inside 3 sigma of the prediction.
        """
        p = self.params
        cands = [z_th, 2.0 * p.flip_axis_rad - z_th]
        if p.flip_half_turn:
            cands.append(z_th + math.pi)
        res = sorted((abs(_wrap(c - pred_th)), i, _wrap(c - pred_th)) for i, c in enumerate(cands))
        s_th = math.sqrt(self._theta_var() + r_th)
        best, second = res[0], res[1]
        distinct = abs(_wrap(cands[best[1]] - cands[second[1]])) > 3.0 * math.sqrt(r_th)
        ambiguous = distinct and second[0] < 3.0 * s_th
        if best[1] != 0 and not ambiguous:
            self.flips += 1
        return best[2], ambiguous

    def _reset_to_fix(self, zx: float, zy: float, z_th: float, R: np.ndarray) -> None:
        """Lost (a run of gated-out fixes): restart the pose from the fix, keep the bias."""
        mx, my, mt = self.beacon_mount
        th = _wrap(z_th - mt)
        c, s = math.cos(th), math.sin(th)
        x4 = [zx - (c * mx - s * my), zy - (s * mx + c * my), th, self._x[3]]
        P = self.P
        P[:3, :] = 0.0
        P[:, :3] = 0.0
        P[:3, :3] = R  # the fix becomes the prior; a flipped heading fails later and resets again
        self._set_pose_state(x4, P)
        self._rejects = 0
        self.resets += 1

    def on_landmark_obs(self, t_s: float, d: dict):
        lm = self._landmark_seen(t_s, d)
        if lm is None:
            return False
        (r, bearing), H = self._landmark_prediction(lm)
        R = self._landmark_R(float(d["range"]))
        innov = np.array([float(d["range"]) - r, _wrap(float(d["bearing"]) - bearing)])
        return self._update(t_s, "landmark_obs", innov, H, R)

    def _landmark_prediction(self, lm):
        """Predicted (range, bearing) of landmark ``lm`` and H, with the blocks' errors."""
        pred, H = landmark_model(self._x, self.landmark_mount, lm)
        H = _pad(H, self.n_state)
        for b in self.blocks:
            pred, H = b.landmark(self.kf.x, pred, H, lm)
        return pred, H

    def _update(self, t_s: float, stream: str, innov, H, R) -> bool:
        """Gated Joseph-form update with innovation ``innov`` (angles already wrapped):
        :func:`~indoorloc.fusion.ekf.kernels.update`."""
        if self.filterpy:
            return self._update_filterpy(t_s, stream, innov, H, R)
        kf, dof = self.kf, len(innov)
        gate = self._gates[dof]
        H = _pad(np.asarray(H, dtype=float), self.n_state)
        innov, R = np.asarray(innov, dtype=float), np.ascontiguousarray(R, dtype=float)
        nis = kernels.update(kf.x, kf.P, innov, H, R, gate)
        ok = nis <= gate
        self.nis_log.append((t_s, stream, nis, dof, ok))
        if ok:
            self._x = kf.x[:4].tolist()
        return ok

    def _update_filterpy(self, t_s: float, stream: str, innov, H, R) -> bool:
        """:meth:`_update` through filterpy (its Joseph form); H may leave out the
        trailing states (zero columns)."""
        Hn = _pad(H, self.n_state)
        S = Hn @ self.kf.P @ Hn.T + R
        nis = float(innov @ np.linalg.solve(S, innov))
        dof = len(innov)
        ok = nis <= self._gates[dof]
        self.nis_log.append((t_s, stream, nis, dof, ok))
        if not ok:
            return False
        # innov is z - h(x) already (angles wrapped): pass it as z against a zero h(x).
        self.kf.update(innov, lambda _x: Hn, lambda _x: np.zeros(dof), R=R)
        self.kf.x[2] = wrap_angle(self.kf.x[2])
        self.kf.P = 0.5 * (self.kf.P + self.kf.P.T)
        self._x = self.kf.x[:4].tolist()
        return True

    # --- diagnostics -------------------------------------------------------------------
    def nis_frame(self) -> pd.DataFrame:
        """The NIS of every gated update: t, stream, nis, dof, accepted."""
        return pd.DataFrame(self.nis_log, columns=["t", "stream", "nis", "dof", "accepted"])


EKF._runs_as = EKF
