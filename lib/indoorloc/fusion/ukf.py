"""The EKF's model through the unscented Kalman filter, on filterpy's sigma points.

Same state (x, y, theta, gyro bias), inputs, noise (the EKF's own ``_beacon_R`` and
``_landmark_R``, ``fix_var_factor`` included), gating, flip handling and landmark
guards as :class:`~indoorloc.fusion.ekf.EKF`; the difference is how the non-linear motion and
measurement models carry the uncertainty: sigma points (van der Merwe's scaled set)
instead of Jacobians. Angles need care in three places: the mean of sigma points (a
circular mean for theta), residuals (wrapped), and the state update (wrapped).

The filter object is filterpy's ``UnscentedKalmanFilter`` (its sigma points and weights;
filterpy is imported when a UKF is made, not with this module). Prediction and update
are compiled (:func:`~indoorloc.fusion.ekf.kernels.ukf_predict`,
:func:`~indoorloc.fusion.ekf.kernels.ukf_update`); filterpy's ``predict`` and ``update``
with the hooks below are their reference in the tests. The update is filterpy's
``P - K S K^T``, not the Joseph form; P is symmetrised after every step.
"""

from __future__ import annotations

import math

import numpy as np

from ..geometry import wrap_angle
from .base import register_method
from .ekf import EKF, EKFParams, _wrap, kernels

__all__ = ["UKF"]

# which components of a measurement are angles (the update kernel's ``angles``)
BIAS_ANGLES = np.array([False])
XY_ANGLES = np.array([False, False])
XY_HEADING_ANGLES = np.array([False, False, True])
RANGE_BEARING_ANGLES = np.array([False, True])


def _state_mean(sigmas, Wm):
    x = Wm @ sigmas
    x[2] = math.atan2(Wm @ np.sin(sigmas[:, 2]), Wm @ np.cos(sigmas[:, 2]))
    return x


def _upper_cholesky(A):
    # filterpy's default, scipy.linalg.cholesky: the same factor U (U^T U = A), but its
    # argument checks cost more than the factorisation of a 4x4
    return np.linalg.cholesky(A).T


def _state_residual(a, b):
    d = np.subtract(a, b)
    d[2] = _wrap(d[2])
    return d


def _state_add(x, dx):
    out = np.add(x, dx)
    out[2] = _wrap(out[2])
    return out


@register_method("ukf")
class UKF(EKF):
    """Unscented Kalman filter on the EKF's model (``filterpy.kalman.UnscentedKalmanFilter``
    holds its state and sigma-point weights; its steps are compiled kernels).

    Parameters
    ----------
    alpha, beta, kappa : float
        Sigma-point spread (van der Merwe 2004): alpha = 0.1 keeps the points within
        a few sigma of the mean for a 4-state, beta = 2 is optimal for Gaussians.
    """

    def __init__(
        self,
        robot=None,
        meta=None,
        params: EKFParams | None = None,
        landmarks=None,
        alpha: float = 0.1,
        beta: float = 2.0,
        kappa: float = 0.0,
    ):
        from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

        points = MerweScaledSigmaPoints(
            4, alpha, beta, kappa, sqrt_method=_upper_cholesky, subtract=_state_residual
        )
        self.kf = UnscentedKalmanFilter(
            dim_x=4,
            dim_z=3,
            dt=0.0,
            hx=None,
            fx=None,
            points=points,
            x_mean_fn=_state_mean,
            residual_x=_state_residual,
            state_add=_state_add,
        )
        super().__init__(robot, meta, params, landmarks)
        self.dense = False  # no Jacobian F for the smoother

    @property
    def _x(self):
        return [float(v) for v in self.kf.x]

    @_x.setter
    def _x(self, value):
        self.kf.x = np.asarray(value, dtype=float)

    @property
    def P(self) -> np.ndarray:
        return self.kf.P.copy()

    def _theta_var(self) -> float:
        return float(self.kf.P[2, 2])

    def estimate_row(self) -> tuple[float, ...]:
        (a, b, c), (_, d, e), (_, _, f) = self.kf.P[:3, :3].tolist()
        return (*self.kf.x[:3].tolist(), a, b, c, d, e, f)

    def _set_P(self, P: np.ndarray) -> None:
        self.kf.P = 0.5 * (P + P.T)

    # --- prediction -----------------------------------------------------------------------
    def _sigma_weights(self) -> np.ndarray:
        """filterpy's sigma-point weights (Wm, Wc) and scale lambda + n, for the kernel."""
        pts = self.kf.points_fn
        W = np.zeros((3, len(pts.Wm)))
        W[0], W[1], W[2, 0] = pts.Wm, pts.Wc, pts.alpha**2 * (pts.n + pts.kappa)
        return W

    def _predict(self, dt: float, dP: float, w: float, gyro: bool, q_th: float) -> None:
        """The unscented prediction (sigma points through the motion model, their
        circular mean and wrapped spread, plus Q), compiled
        (:func:`~indoorloc.fusion.ekf.kernels.ukf_predict`): filterpy's ``predict`` with
        :func:`unicycle_mean` and :func:`process_noise` is its reference in the tests."""
        kf = self.kf
        W, cfg = self._weights, self._cfg
        kernels.ukf_predict(kf.x, kf.P, self._Q, W, cfg, dt, dP, w, int(gyro), q_th)  # int: see EKF

    # --- updates --------------------------------------------------------------------------
    def _ukf_update(self, t_s: float, stream: str, z, R, hx, angles) -> bool:
        """Gated unscented update of measurement ``z`` with model ``hx`` (vectorised: a
        row of measurements per row of states), ``angles`` flagging its angle components:
        :func:`~indoorloc.fusion.ekf.kernels.ukf_update` on fresh sigma points (several
        updates may share one prediction)."""
        kf = self.kf
        sig = kernels.sigma_points(kf.x, kf.P, self._weights)
        sig_h = np.ascontiguousarray(hx(sig), dtype=float)
        z = np.asarray(z, dtype=float)
        gate = self._gates[len(z)]
        nis = kernels.ukf_update(kf.x, kf.P, sig, sig_h, z, R, self._weights, angles, gate)
        ok = nis <= gate
        self.nis_log.append((t_s, stream, nis, len(z), ok))
        return ok

    def _zero_rate_update(self, t_s: float, w_rad_s: float) -> None:
        R = np.array([[self.params.gyro_sample_std_rad_s**2]])
        self._ukf_update(t_s, "gyro", np.array([w_rad_s]), R, lambda s: s[..., 3:4], BIAS_ANGLES)

    def on_beacon(self, t_s: float, d: dict):
        self._advance(t_s)
        if not self._fix_due():  # EKFParams.min_fix_travel_m, as in EKF.on_beacon
            return False
        p = self.params
        mx, my, mt = self.beacon_mount

        def hx(s):
            th = s[..., 2]
            c, sn = np.cos(th), np.sin(th)
            return np.stack(
                [s[..., 0] + c * mx - sn * my, s[..., 1] + sn * mx + c * my, _wrap(th + mt)], -1
            )

        px, py, pth = hx(self.kf.x).tolist()
        R = self._beacon_R(d, px, py)
        zx, zy, dth = self._delayed_fix_shift(t_s, float(d["x"]), float(d["y"]), pth)
        r_th, ambiguous = self._heading_residual(float(d["theta"]), pth - dth, R[2, 2])
        if ambiguous or not p.use_beacon_heading:
            z = np.array([zx, zy])
            R2 = np.ascontiguousarray(R[:2, :2])
            ok = self._ukf_update(t_s, "beacon", z, R2, lambda s: hx(s)[..., :2], XY_ANGLES)
        else:
            z = np.array([zx, zy, _wrap(pth + r_th)])  # the chosen heading hypothesis
            ok = self._ukf_update(t_s, "beacon", z, R, hx, XY_HEADING_ANGLES)
        return self._fix_outcome(ok, zx, zy, float(d["theta"]), R)

    def on_landmark_obs(self, t_s: float, d: dict):
        lm = self._landmark_seen(t_s, d)
        if lm is None:
            return False
        mx, my, mt = self.landmark_mount

        def hx(s):
            th = s[..., 2]
            c, sn = np.cos(th), np.sin(th)
            dx = lm[0] - (s[..., 0] + c * mx - sn * my)
            dy = lm[1] - (s[..., 1] + sn * mx + c * my)
            return np.stack([np.hypot(dx, dy), _wrap(np.arctan2(dy, dx) - th - mt)], -1)

        R = self._landmark_R(float(d["range"]))
        z = np.array([float(d["range"]), wrap_angle(float(d["bearing"]))])
        return self._ukf_update(t_s, "landmark_obs", z, R, hx, RANGE_BEARING_ANGLES)


UKF._runs_as = UKF
