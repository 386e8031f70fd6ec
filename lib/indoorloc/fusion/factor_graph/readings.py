"""The readings' geometry: sightings and beacon fixes seen from the keyframe they hang
on (through the mount and the dead-reckoned offset), Northstar's frame error as a chain,
and the landmark sensor's calibration given the poses. NumPy only."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from ...geometry import wrap_angle
from ..ekf import EKFParams
from .motion import _compose, _rot3


def landmark_rows(sensor, off, off_cov, r, b, vr, vb):
    """Sightings as the bearing-range factors of the keyframes they hang on.

    A sighting (range ``r`` m, bearing ``b`` rad, their variances ``vr``, ``vb``) taken
    ``off`` (n, 3: the dead-reckoned motion from the keyframe, covariance ``off_cov``
    (n, 3, 3) in the keyframe's frame) after its keyframe, by a sensor mounted at
    ``sensor[:3]`` (x m, y m, yaw rad) that reads ``sensor[3]`` m short: the point it
    saw, in polar form from the keyframe, and its covariance (bearing, range), the
    reading's and the offset's moved through the geometry to first order.

    Returns (bearing rad, range m, covariance (n, 2, 2), usable): a point within 1 mm of
    the keyframe has no bearing.
    """
    mx, my, mth, r_off = sensor
    ox, oy, oth = off[:, 0], off[:, 1], off[:, 2]
    c, s = np.cos(oth), np.sin(oth)
    tx, ty, tth = ox + c * mx - s * my, oy + s * mx + c * my, oth + mth
    rr = r - r_off
    ct, st, cb, sb = np.cos(tth), np.sin(tth), np.cos(b), np.sin(b)
    qx, qy = rr * cb, rr * sb  # the point in the sensor's frame
    px, py = tx + ct * qx - st * qy, ty + st * qx + ct * qy  # ... in the keyframe's
    q2 = np.maximum(px * px + py * py, 1e-12)
    rb = np.sqrt(q2)
    n = len(r)
    dp = np.empty((n, 2, 2))  # d point / d (range, bearing)
    dp[:, 0, 0], dp[:, 0, 1] = ct * cb - st * sb, -rr * (ct * sb + st * cb)
    dp[:, 1, 0], dp[:, 1, 1] = st * cb + ct * sb, rr * (ct * cb - st * sb)
    Jo = np.zeros((n, 2, 3))  # d point / d offset
    Jo[:, 0, 0] = Jo[:, 1, 1] = 1.0
    Jo[:, 0, 2], Jo[:, 1, 2] = -(py - oy), px - ox
    Cp = dp * np.stack([vr * np.ones(n), vb * np.ones(n)], axis=1)[:, None, :] @ dp.transpose(
        0, 2, 1
    ) + Jo @ off_cov @ Jo.transpose(0, 2, 1)
    dpol = np.empty((n, 2, 2))  # d (bearing, range) / d point
    dpol[:, 0, 0], dpol[:, 0, 1] = -py / q2, px / q2
    dpol[:, 1, 0], dpol[:, 1, 1] = px / rb, py / rb
    return np.arctan2(py, px), rb, dpol @ Cp @ dpol.transpose(0, 2, 1), rb > 1e-3


def _sensor_in_keyframe(mount, off):
    """The sensor's pose (n, 3) in its keyframe's frame: the offset, then the mount."""
    return _compose(off, np.broadcast_to(np.asarray(mount, dtype=float), off.shape))


def _offset_jacobian(off, t) -> np.ndarray:
    """d (a point ``t`` (n, 2) of the keyframe's frame, or the keyframe's pose) / d the
    offset ``off`` (n, 3): the point moves with the offset and turns about its start."""
    n = len(off)
    J = np.zeros((n, 3, 3))
    J[:, 0, 0] = J[:, 1, 1] = J[:, 2, 2] = 1.0
    J[:, 0, 2], J[:, 1, 2] = -(t[:, 1] - off[:, 1]), t[:, 0] - off[:, 0]
    return J


def beacon_rows(mount, off, off_cov, z, v):
    """Beacon fixes as pose priors on the keyframes they hang on.

    A fix ``z`` (n, 3: the sensor's x, y and resolved heading in the room, room-frame
    variances ``v``) taken ``off`` after its keyframe (as :func:`landmark_rows`) by a
    sensor mounted at ``mount``: the keyframe pose it implies, ``X = Z (off M)^-1``, and
    that pose's covariance in its own frame (the prior's error frame), the room-frame
    variances moved through the lever arm and the offset's covariance added.
    """
    T = _sensor_in_keyframe(mount, off)
    th = z[:, 2] - T[:, 2]
    c, s = np.cos(th), np.sin(th)
    ux, uy = -(c * T[:, 0] - s * T[:, 1]), -(s * T[:, 0] + c * T[:, 1])  # X - Z, room frame
    n = len(z)
    A = np.zeros((n, 3, 3))
    A[:, 0, 0] = A[:, 1, 1] = A[:, 2, 2] = 1.0
    A[:, 0, 2], A[:, 1, 2] = -uy, ux
    R = _rot3(-th)
    RA = R @ A
    J = _offset_jacobian(off, np.zeros((n, 2)))
    J[:, 0, 2], J[:, 1, 2] = off[:, 1], -off[:, 0]  # the keyframe, the offset before it
    cov = (RA * v[:, None, :]) @ RA.transpose(0, 2, 1) + J @ off_cov @ J.transpose(0, 2, 1)
    return np.column_stack([z[:, 0] + ux, z[:, 1] + uy, th]), cov


def position_fix_rows(mount, off, off_cov, z, v, heading):
    """Fixes whose heading is ambiguous, as GTSAM's known-landmark factor on the
    keyframe: the fix (room) seen at the sensor's place ``t`` (keyframe frame), error
    ``X^-1 z - t`` in the keyframe's frame; the room-frame variances turned into that
    frame at ``heading`` (the filter's: a heading error turns the ellipse, not its mean)
    and the offset's covariance added. Returns ``t`` (n, 2) and the covariance (n, 2, 2).
    """
    T = _sensor_in_keyframe(mount, off)
    R = _rot3(-heading)[:, :2, :2]
    J = _offset_jacobian(off, T[:, :2])[:, :2, :]
    cov = (R * v[:, None, :2]) @ R.transpose(0, 2, 1) + J @ off_cov @ J.transpose(0, 2, 1)
    return T[:, :2], cov


def frame_chain(d, slow, offset, corr_length_m):
    """Northstar's frame error at the chain's n variables as GTSAM factors' variances.

    The error at variable j is ``o + s_j``: ``o`` constant (the frame's offsets, variance
    ``offset`` (3,): x, y, heading), ``s_j`` Gauss-Markov in travel (variance ``slow``
    (n, 3) at j, correlation ``exp(-d / corr_length_m)`` over travel ``d``), as the
    coloured filter's ``beacon_error`` block has it. As a chain (AR(1)) of stationary
    variance ``sigma^2 = slow + offset`` and the same correlation over each link ``d_j``,
    ``phi = (slow e^{-d/L} + offset) / sigma^2``, its density is exactly that of
    between-factors ``e_{j+1} - e_j`` of variance ``sigma^2 (1 - phi^2) / phi`` and a
    prior on each variable of precision ``(1 - phi) / (2 sigma^2 (1 + phi))`` from each
    of its links, plus ``1 / (2 sigma^2)`` at both ends of the chain (expand the AR(1)'s
    quadratic form). Returns the priors' variances (n, 3) and the links' (n - 1, 3).
    """
    slow = np.atleast_2d(slow)
    offset = np.asarray(offset, dtype=float)
    link = np.sqrt(slow[:-1] * slow[1:])
    var = link + offset
    phi = (link * np.exp(-np.asarray(d, dtype=float) / corr_length_m)[:, None] + offset) / var
    phi = np.clip(phi, 1e-12, 1.0 - 1e-9)
    half = (1.0 - phi) / (2.0 * var * (1.0 + phi))
    info = np.zeros_like(slow)
    info[:-1] += half
    info[1:] += half
    info[0] += 0.5 / (slow[0] + offset)
    info[-1] += 0.5 / (slow[-1] + offset)
    return 1.0 / info, var * (1.0 - phi * phi) / phi


def _sighting_residuals(X, L, m, r, b):
    """Bearing and range residuals (rad, m: predicted less read) of sightings ``r``, ``b``
    of landmarks ``L`` (n, 2) from poses ``X`` (n, 3), for the landmark sensor's
    calibration ``m`` (mount x, y, yaw; range offset); and the sensor-to-landmark vector
    (dx, dy), its squared length and length."""
    c, s = np.cos(X[:, 2]), np.sin(X[:, 2])
    px = X[:, 0] + c * m[0] - s * m[1]
    py = X[:, 1] + s * m[0] + c * m[1]
    dx, dy = L[:, 0] - px, L[:, 1] - py
    q2 = dx * dx + dy * dy
    q = np.sqrt(q2)
    return wrap_angle(np.arctan2(dy, dx) - X[:, 2] - m[2] - b), q - (r - m[3]), dx, dy, q2, q


CHI2_1_MEDIAN = 0.454936
"""Median of the chi-square distribution with one degree of freedom."""


def noise_scales(poses, landmarks, sightings, sensor) -> np.ndarray:
    """How much the sightings' residuals say their stated variances should be scaled:
    (range, bearing) multipliers, a robust variance-component estimate (Foerstner 1979):
    the median of each squared whitened residual over the chi-square's with one degree
    of freedom. ``sightings`` rows as :func:`sensor_update` takes them, their variances
    as stated. A fit absorbs part of each residual, so the estimate errs low, by little
    where many readings share each pose (measured on matched logs: within 15 %)."""
    L = np.array([landmarks[int(j)] for j in sightings[:, 0]])
    eb, er, *_ = _sighting_residuals(poses, L, sensor, sightings[:, 1], sightings[:, 2])
    w = np.column_stack([er * er / sightings[:, 3], eb * eb / sightings[:, 4]])
    return np.median(w, axis=0) / CHI2_1_MEDIAN


def sensor_update(poses, landmarks, sightings, prior, prior_std, start, huber_k, steps=5):
    """The landmark sensor's calibration, mount (x m, y m, yaw rad) and range offset (m,
    read less true), that minimises, given the keyframe poses and the landmarks, the
    sightings' cost (Huber, as in the graph) and its prior (``prior``, ``prior_std``; a
    std of 0 holds that unknown at its prior): Gauss-Newton from ``start``, the Huber
    kernel as iteratively reweighted least squares. ``sightings`` rows are (landmark,
    range m, bearing rad, range variance, bearing variance), each seen from the robot's
    pose in that row of ``poses`` (n, 3). Returns the calibration and its covariance
    (4, 4)."""
    L = np.array([landmarks[int(j)] for j in sightings[:, 0]])
    r, b, vr, vb = sightings[:, 1], sightings[:, 2], sightings[:, 3], sightings[:, 4]
    X = poses
    c, s = np.cos(X[:, 2]), np.sin(X[:, 2])
    m = np.array(start, dtype=float)
    held = np.asarray(prior_std) == 0
    info0 = np.where(held, 1.0, 1.0 / np.square(np.where(held, 1.0, prior_std)))
    for _ in range(steps):
        eb, er, dx, dy, q2, q = _sighting_residuals(X, L, m, r, b)
        # d(bearing, range) / d(mount): through the sensor's place, and the yaw directly
        dbx, dby = dy / q2, -dx / q2  # d bearing / d(px, py)
        drx, dry = -dx / q, -dy / q
        one, zero = np.ones_like(q), np.zeros_like(q)
        Jb = np.column_stack([dbx * c + dby * s, -dbx * s + dby * c, -one, zero])
        Jr = np.column_stack([drx * c + dry * s, -drx * s + dry * c, zero, one])
        wb, wr = 1.0 / vb, 1.0 / vr
        for e, w in ((eb, wb), (er, wr)):  # Huber weights on the whitened residuals
            a = np.abs(e) * np.sqrt(w)
            w *= np.where(a > huber_k, huber_k / np.maximum(a, 1e-300), 1.0)
        A = Jb.T @ (wb[:, None] * Jb) + Jr.T @ (wr[:, None] * Jr) + np.diag(info0)
        y = -(Jb.T @ (wb * eb) + Jr.T @ (wr * er)) + info0 * (np.asarray(prior) - m)
        A[held], A[:, held], y[held] = 0.0, 0.0, 0.0
        A[held, held] = 1.0
        dm = np.linalg.solve(A, y)
        m = m + dm
        if np.abs(dm).max() < 1e-7:
            break
    cov = np.linalg.inv(A)
    cov[held], cov[:, held] = 0.0, 0.0  # held: known exactly
    return m, cov


def _resolve_heading(z_th, pred_th, th_var, r_th, p: EKFParams) -> tuple[np.ndarray, np.ndarray]:
    """The beacon heading hypotheses nearest the predictions and whether each is ambiguous
    (the filter's rule, :meth:`~indoorloc.fusion.ekf.EKF._heading_residual`); arrays."""
    cands = [z_th, 2.0 * p.flip_axis_rad - z_th] + ([z_th + math.pi] if p.flip_half_turn else [])
    C = np.column_stack(cands)
    order = np.argsort(np.abs(wrap_angle(C - pred_th[:, None])), axis=1, kind="stable")
    rows = np.arange(len(C))
    c0, c1 = C[rows, order[:, 0]], C[rows, order[:, 1]]
    d1 = np.abs(wrap_angle(c1 - pred_th))
    distinct = np.abs(wrap_angle(c0 - c1)) > 3.0 * np.sqrt(r_th)
    return c0, distinct & (d1 < 3.0 * np.sqrt(th_var + r_th))


def _target(reading) -> int:
    """What a reading sees: the landmark or marker id (-1 for a beacon without one)."""
    d = reading[2]
    return int(d.get("landmark_id", d.get("beacon_id", -1)))


def _landmark_std(landmarks) -> dict[int, tuple[float, float]]:
    if isinstance(landmarks, pd.DataFrame) and {"std_x", "std_y"} <= set(landmarks.columns):
        return {
            int(i): (float(a), float(b))
            for i, a, b in landmarks[["landmark_id", "std_x", "std_y"]].itertuples(index=False)
        }
    return {}
