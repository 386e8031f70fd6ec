"""Fiducial fixes whose marker map errs: the map error of each marker as filter states.

A fiducial fix (the ENMT482 TurtleBot's, :mod:`indoorloc.logs.importers.enmt482`) is the
camera's pose computed from a sighting of marker ``j`` and that marker's pose in a map,

    z_k = m_hat_j (+) inverse(s_k),        m_hat_j = m_j + e_j,

with ``s_k`` the marker's pose in the camera frame and ``m_hat_j`` the mapped pose, wrong
by ``e_j``. To first order about the true camera pose ``c_k``,

    z_k = c_k + J_k e_j + v_k,        J_k = d(m (+) b) / d m = [[1, 0, -(z_y - m_y)],
                                                              [0, 1,  (z_x - m_x)],
                                                              [0, 0,  1]],

(the marker's heading error swings the camera about the marker: the lever arm from the
marker to the camera), ``v_k`` the sighting's own noise. ``e_j`` is the same in every
fix from marker ``j``: a filter that takes the fixes' total spread ``J_k Sigma_j J_k^T``
as independent noise (``ekf_scale`` with its ``fix_var_factor``) believes that a run of
sightings of one marker averages ``e_j`` away, and is overconfident right after it.

:class:`MarkerMapEKF` carries ``e_j`` (3 states per marker of the map) next to the
:class:`~indoorloc.fusion.ekf.ScaleEKF` states: state augmentation for correlated
measurement errors (Bar-Shalom, Li & Kirubarajan 2001, Sec. 8.3; the map-error states
of Smith, Self & Cheeseman's stochastic map, 1990), with

* prior ``e_j ~ N(0, (1 - w) Sigma_j)``, ``Sigma_j`` the marker's covariance in
  ``beacon_map.csv`` (``[sensors.beacon.markers]`` in meta.toml) and ``w`` the share of it
  that is new in every sighting (:attr:`MarkerErrorParams.white_frac`);
* dynamics ``e_j <- phi e_j``, ``phi = exp(-dt / tau)``, with process noise
  ``(1 - phi^2)(1 - w) Sigma_j`` (first-order Gauss-Markov, stationary at the prior); the
  default ``tau = inf`` is a constant map error, the model of a map that does not move;
* measurement ``z_k = h(x) + J_k e_j + v_k``, ``H = [H_pose, 0, ..., J_k, ..., 0]``,
  ``R = w J_k Sigma_j J_k^T`` (the fix's innovation is gated, its heading reflections
  tested and its clock shifted as :class:`~indoorloc.fusion.ekf.EKF` does).

Each sighting thus observes ``pose + e_j``; the odometry links the poses between
sightings of different markers, so that the filter learns the markers' errors and does
not count repeated sightings of one marker as new information about the pose. A fix with
no marker id, or from a marker the map does not list, is a white fix, as in
:class:`~indoorloc.fusion.ekf.ScaleEKF`.

On ENMT482 the model does not hold (the "Real robots" chapter): against the SLAM pose a
marker's fixes decorrelate within seconds and agree again on a later visit
(:func:`indoorloc.report.fix_error_correlation`), the map's covariance being the spread
of the sightings about that pose rather than the error of the mapped marker, and the
filter's own innovations reject a constant map error (a fifth of the fixes gated
out). :class:`~indoorloc.fusion.ekf.ScaleEKF` stays the chapter's filter for that log.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, replace

import numpy as np
import pandas as pd

from ..logs import Log
from ..logs.sensors import sensor_value
from .base import register_method
from .ekf import (
    EKF,
    SCALE_EKF_PARAMS,
    EKFParams,
    OdometryScaleParams,
    beacon_model,
    sensor_mount,
)

__all__ = [
    "MarkerErrorParams",
    "MarkerMapEKF",
    "marker_map",
    "marker_table",
    "point_landmarks",
    "point_noise",
    "point_noise_params",
    "point_options",
]

POINT_COLUMNS = ("beacon_id", "rel_x", "rel_y")
"""``beacon.csv`` columns :func:`point_landmarks` needs: the marker's id and its position
in the camera frame (x forward, y left)."""

_COV_KEYS = ("c00", "c01", "c02", "c11", "c12", "c22")
"""A marker's covariance in ``[sensors.beacon.markers.<id>]``: the upper triangle."""


@dataclass(frozen=True)
class MarkerErrorParams:
    """How :class:`MarkerMapEKF` splits a fix's stated error into shared and new parts."""

    white_frac: float = 0.1
    """Share of the stated per-sighting variance that is new in every sighting (the
    rest is the marker's shared error). On ENMT482 two sightings of one marker within
    0.3 s, one carried onto the other by the odometry (no reference pose), differ by 4-8 %
    of their summed stated variance (median-based, x, y and heading): 0.1 is the round
    figure above that."""
    corr_time_s: float = math.inf
    """Correlation time of a marker's error (s): infinite for a constant map error; a
    finite one lets a marker's error decorrelate, as a sighting error that follows the
    viewpoint does."""

    def __post_init__(self):
        if not 0.0 < self.white_frac < 1.0:
            raise ValueError(f"white_frac must be in (0, 1), found {self.white_frac!r}")
        if not self.corr_time_s > 0.0:
            raise ValueError(f"corr_time_s must be positive, found {self.corr_time_s!r}")


def marker_table(ids, poses, covs) -> dict:
    """``[sensors.beacon.markers]`` for meta.toml: id -> x_m, y_m, theta_rad, c00..c22.

    ``poses`` (N, 3) are the markers' map poses, ``covs`` (N, 3, 3) their covariances.
    """
    out = {}
    for i, p, c in zip(ids, np.asarray(poses, float), np.asarray(covs, float), strict=True):
        entry = {"x_m": float(p[0]), "y_m": float(p[1]), "theta_rad": float(p[2])}
        for key in _COV_KEYS:
            entry[key] = float(c[int(key[1]), int(key[2])])
        out[str(int(i))] = entry
    return out


def marker_map(meta: dict) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """The marker map of a log's meta: id -> (map position (2,), covariance (3, 3)).

    Empty when the log has no ``[sensors.beacon.markers]`` table. A covariance that is
    not symmetric positive definite raises ``ValueError`` naming the marker.
    """
    table = sensor_value(meta, "beacon", "", "markers", {})
    out = {}
    for key, m in table.items():
        c = [float(m[k]) for k in _COV_KEYS]
        cov = np.array([[c[0], c[1], c[2]], [c[1], c[3], c[4]], [c[2], c[4], c[5]]])
        if np.linalg.eigvalsh(cov)[0] <= 0.0:
            raise ValueError(f"meta.toml: sensors.beacon.markers.{key}: covariance not positive")
        out[int(key)] = (np.array([float(m["x_m"]), float(m["y_m"])]), cov)
    return out


@register_method("ekf_marker")
class MarkerMapEKF(EKF):
    """``ekf_scale`` plus each fiducial marker's map error as three states.

    So that a marker's repeated sightings are not independent fixes; ``ekf_scale`` is
    the EKF with its ``odometry_scales`` block.

    Parameters
    ----------
    robot, meta, params, landmarks
        As for :class:`~indoorloc.fusion.ekf.EKF` (``params`` defaults to
        :data:`~indoorloc.fusion.ekf.SCALE_EKF_PARAMS`); the marker map comes from
        ``meta`` (:func:`marker_map`).
    odometry_scale : OdometryScaleParams
        The ``odometry_scales`` block's settings.
    errors : MarkerErrorParams
        The split of each sighting's stated error, and the errors' correlation time.
    """

    def __init__(self, robot=None, meta=None, params=None, landmarks=None,
                 odometry_scale=None, errors: MarkerErrorParams | None = None):  # fmt: skip
        self.errors = errors or MarkerErrorParams()
        super().__init__(
            robot,
            meta,
            params or SCALE_EKF_PARAMS,
            landmarks,
            blocks=(odometry_scale or OdometryScaleParams(),),
        )
        self.markers = marker_map(self.meta)
        self.i_marker = {j: self.n_state + 3 * k for k, j in enumerate(sorted(self.markers))}
        self.n_state += 3 * len(self.markers)
        self.kf = self._new_filter(self.n_state)

    def start(self, t_s: float, pose0, cov0=None) -> None:
        super().start(t_s, pose0, cov0)
        P = np.array(self.kf.P)
        shared = 1.0 - self.errors.white_frac
        for j, i in self.i_marker.items():
            P[i : i + 3, i : i + 3] = shared * self.markers[j][1]
        self.kf.P = P

    def marker_error(self, marker_id: int) -> np.ndarray:
        """Current estimate of marker ``marker_id``'s map error (x_m, y_m, theta_rad)."""
        i = self.i_marker[int(marker_id)]
        return self.kf.x[i : i + 3].copy()

    def _predict(self, dt: float, dP: float, w: float, gyro: bool, q_th: float) -> None:
        super()._predict(dt, dP, w, gyro, q_th)
        tau = self.errors.corr_time_s
        if not self.markers or math.isinf(tau):
            return  # a constant map error: F = I and Q = 0 on its states
        phi = math.exp(-dt / tau)
        i0 = 7
        x, P, F = self.kf.x, self.kf.P, self.kf.F
        x[i0:] *= phi
        P[i0:, :] *= phi
        P[:, i0:] *= phi
        F[i0:, :] *= phi  # the step's transition, as the RTS smoother reads it
        shared = (1.0 - self.errors.white_frac) * (1.0 - phi * phi)
        for j, i in self.i_marker.items():
            P[i : i + 3, i : i + 3] += shared * self.markers[j][1]
        self.kf.x_prior, self.kf.P_prior = x.copy(), P.copy()

    def on_beacon(self, t_s: float, d: dict):
        j = d.get("beacon_id")
        if j is None or not math.isfinite(float(j)) or int(j) not in self.i_marker:
            return super().on_beacon(t_s, d)
        self._advance(t_s)
        if not self._fix_due():
            return False
        i = self.i_marker[int(j)]
        m_xy, sigma = self.markers[int(j)]
        (px, py, pth), H = beacon_model(self._x, self.beacon_mount)
        zx, zy, dth = self._delayed_fix_shift(t_s, float(d["x"]), float(d["y"]), pth)
        J = np.array([[1.0, 0.0, m_xy[1] - zy], [0.0, 1.0, zx - m_xy[0]], [0.0, 0.0, 1.0]])
        total = J @ sigma @ J.T
        R = self.errors.white_frac * total
        ex, ey, eth = J @ self.kf.x[i : i + 3]
        Hn = np.zeros((3, self.n_state))
        Hn[:, :4] = H
        Hn[:, i : i + 3] = J
        r_th, ambiguous = self._heading_residual(float(d["theta"]), pth + eth - dth, R[2, 2])
        innov = np.array([zx - px - ex, zy - py - ey, r_th])
        if ambiguous or not self.params.use_beacon_heading:
            ok = self._update(t_s, "beacon", innov[:2], Hn[:2], R[:2, :2])
        else:
            ok = self._update(t_s, "beacon", innov, Hn, R)
        return self._fix_outcome(ok, zx, zy, float(d["theta"]), total)


def _sightings(log: Log):
    b = log.beacon
    if b is None or any(c not in b for c in POINT_COLUMNS):
        raise ValueError(f"beacon.csv: point sightings need column(s) {', '.join(POINT_COLUMNS)}")
    markers = marker_map(log.meta)
    ids = b["beacon_id"].to_numpy(dtype=int)
    unknown = sorted(set(ids.tolist()) - set(markers))
    if unknown:
        raise ValueError(f"meta.toml: sensors.beacon.markers: no marker {unknown} (in beacon.csv)")
    return b, ids, markers


def point_landmarks(log: Log) -> Log:
    """A copy of a fiducial log whose sightings are point landmarks, not full-pose fixes.

    Each row of ``beacon.csv`` (marker ``beacon_id`` at ``rel_x``, ``rel_y`` in the camera
    frame) becomes a row of ``landmark_obs`` (range and bearing of the marker), and the
    markers' mapped positions (``[sensors.beacon.markers]``) become ``landmarks``; the
    ``beacon`` stream is dropped, so that no sighting counts twice. The camera's mount
    is the beacon's (``[sensors.camera.mount]``, read by the EKF's landmark update);
    ``[sensors.beacon]`` stays, so that an estimate is still reported at the camera's
    point (:func:`indoorloc.report.reported_track`). The marker's orientation
    (``rel_theta``, the mapped heading) is not used.
    """
    b, ids, markers = _sightings(log)
    rel = b[["rel_x", "rel_y"]].to_numpy(dtype=float)
    obs = pd.DataFrame(
        {
            "t": b["t"].to_numpy(dtype=float),
            "landmark_id": ids,
            "range": np.hypot(rel[:, 0], rel[:, 1]),
            "bearing": np.arctan2(rel[:, 1], rel[:, 0]),
        }
    )
    seen = sorted(set(ids.tolist()))
    landmarks = pd.DataFrame(
        {
            "landmark_id": seen,
            "x": [markers[j][0][0] for j in seen],
            "y": [markers[j][0][1] for j in seen],
        }
    )
    meta = copy.deepcopy(log.meta)
    mx, my, mt = sensor_mount(meta, "beacon")
    meta.setdefault("sensors", {})["camera"] = {"mount": {"x_m": mx, "y_m": my, "theta_rad": mt}}
    source = meta.setdefault("source", {})
    source["notes"] = [
        *source.get("notes", []),
        "landmark_obs.csv, landmarks.csv: every marker sighting as a point landmark (range "
        "and bearing of the marker's position in the camera frame against its mapped "
        "position; its orientation unused), in place of beacon.csv's full-pose fixes",
    ]
    streams = {k: v for k, v in log.streams.items() if k != "beacon"}
    streams["landmark_obs"], streams["landmarks"] = obs, landmarks
    return Log(meta, streams)


def point_noise(log: Log) -> pd.DataFrame:
    """Range and bearing std of each sighting that the marker map's stated covariance implies.

    The position block ``S`` of marker ``j``'s covariance (``beacon_map.csv``: on
    ENMT482 the spread of single sightings about the poses the map was built from, the
    "Real robots" chapter finds) projected on the line of sight ``u`` (camera to marker,
    in the map frame, from the sighting) and across it ``n``: ``std_range = sqrt(u' S u)``,
    ``std_bearing = sqrt(n' S n) / range``. The heading terms, and with them the
    heading-position cross terms, do not enter. Uses the log's data only.

    Returns
    -------
    DataFrame
        ``t``, ``landmark_id``, ``range``, ``std_range_m``, ``std_bearing_rad``.
    """
    b, ids, markers = _sightings(log)
    rel = b[["rel_x", "rel_y"]].to_numpy(dtype=float)
    r = np.hypot(rel[:, 0], rel[:, 1])
    # the line of sight in the map frame: the bearing turned by the camera's heading as
    # the fix states it (only the direction of the line matters, to a degree or two)
    heading = b["theta"].to_numpy(dtype=float)
    ang = heading + np.arctan2(rel[:, 1], rel[:, 0])
    u = np.column_stack([np.cos(ang), np.sin(ang)])
    n = np.column_stack([-u[:, 1], u[:, 0]])
    S = np.stack([markers[j][1][:2, :2] for j in ids])
    var_r = np.einsum("ni,nij,nj->n", u, S, u)
    var_n = np.einsum("ni,nij,nj->n", n, S, n)
    return pd.DataFrame(
        {
            "t": b["t"].to_numpy(dtype=float),
            "landmark_id": ids,
            "range": r,
            "std_range_m": np.sqrt(var_r),
            "std_bearing_rad": np.sqrt(var_n) / r,
        }
    )


def point_noise_params(log: Log, base: EKFParams = SCALE_EKF_PARAMS) -> EKFParams:
    """``base`` with the landmark noise of :func:`point_noise`'s median sighting.

    The EKF's landmark update takes one range std (here constant:
    ``landmark_range_rel = 0``) and one bearing std for every sighting; the medians over
    the log's sightings stand for them. ``base``'s ``fix_var_factor`` (successive
    sightings share their error) is kept.
    """
    s = point_noise(log)
    return replace(
        base,
        landmark_range_std_m=float(np.median(s["std_range_m"])),
        landmark_range_rel=0.0,
        landmark_bearing_std_rad=float(np.median(s["std_bearing_rad"])),
    )


MAPPED_RANGE_SCALE = OdometryScaleParams(range_std=1e-4)
""":class:`~indoorloc.fusion.ekf.ScaleEKF`'s scale states for sightings against a map that
the same camera built: the range scale is known (prior std 0.01 %, not zero, so that the
smoother's covariances stay invertible). Its default 5 % is for a camera whose ranges
meet a map surveyed by other means (MRCLAM's Vicon-surveyed landmarks); against a map
made from the camera's own ranges, a range scale state has nothing of its own to learn
and takes up other errors (on ENMT482 it drifts to 1.4 % and the ATE rises by a third:
chosen after seeing that log, for the reason given)."""


def point_options(log: Log) -> dict[str, dict]:
    """Keyword arguments of ``ekf_scale`` for :func:`point_landmarks` sightings of ``log``
    (a fiducial log whose markers were mapped with its own camera): the landmark noise of
    :func:`point_noise_params` and :data:`MAPPED_RANGE_SCALE`; as ``options`` for
    :func:`indoorloc.report.analyse` and :func:`indoorloc.report.held_out`."""
    return {"ekf_scale": {"params": point_noise_params(log), "odometry_scale": MAPPED_RANGE_SCALE}}
