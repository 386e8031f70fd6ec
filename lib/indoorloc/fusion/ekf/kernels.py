"""The EKF's array path, compiled: prediction, a run of predictions, the gated update;
the UKF's prediction and update.

Why numba: at the EKF's size (4 to 15 states) the arithmetic of a step is a few
hundred flops, well under a microsecond, while numpy spends about a microsecond on
each call it makes; a prediction through numpy made some twenty of them, and the filter
ran at about 10k messages a second. Compiled, a step costs what its arithmetic costs,
and a whole run of motion messages (:func:`advance_run`) is one call. These kernels are
the only implementation of the array path; ``dense=True`` (filterpy, with the model
functions of :mod:`~indoorloc.fusion.ekf.models` and the blocks' hooks of
:mod:`~indoorloc.fusion.ekf.options`) is the reference the tests hold them to.

The filter's settings and its built-in state blocks reach the kernels as one float
array ``cfg``, laid out by the ``C_*`` indices below (:func:`model_config` writes it;
a block that is absent has index -1).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "advance_run",
    "dead_reckon",
    "heading_input",
    "model_config",
    "motion_noise",
    "predict",
    "rts_backward",
    "sigma_points",
    "ukf_predict",
    "ukf_update",
    "update",
]

TWO_PI = 2.0 * math.pi

# cfg layout: the motion noise of EKFParams, then each built-in block's index and settings
C_TRAVEL_M, C_LATERAL_M, C_TRAVEL_S, C_BIAS_RW = 0, 1, 2, 3
C_GYRO_RATE, C_GYRO_SCALE_RAD, C_WHEEL_M, C_WHEEL_RAD, C_WHEEL_S, C_GYRO_TIMEOUT = range(4, 10)
C_GS, C_GS_TAU, C_GS_STD = 10, 11, 12  # gyro_scale (Eq. 10-11)
C_ODO, C_ODO_RW = 13, 14  # odometry_scales
C_BE, C_BE_CORR, C_BE_SXY, C_BE_STH, C_BE_OFFSET_RW = 15, 16, 17, 18, 19  # beacon_error
N_CFG = 20

KERNEL_BLOCKS = ("gyro_scale", "odometry_scales", "beacon_error", "beacon_geometry", "landmark_yaw")
"""Built-in blocks the kernels carry (``beacon_geometry`` and ``landmark_yaw`` have no
dynamics: a prediction leaves them as they are)."""


def model_config(params, blocks) -> np.ndarray:
    """``cfg`` for the kernels: :class:`EKFParams`' motion noise and the blocks' settings."""
    p = params
    cfg = np.full(N_CFG, -1.0)
    cfg[:10] = (
        p.travel_var_m2_per_m,
        p.lateral_var_m2_per_m,
        p.travel_var_m2_per_s,
        p.bias_rw_var_rad2_s3,
        p.gyro_rate_var_rad2_s,
        p.gyro_scale_var_per_rad,
        p.wheel_heading_var_rad2_per_m,
        p.wheel_heading_var_rad2_per_rad,
        p.wheel_heading_var_rad2_per_s,
        p.gyro_timeout_s,
    )
    for b in blocks:
        bp = b.params
        if b.name == "gyro_scale":
            cfg[C_GS : C_GS_STD + 1] = (b.index, bp.time_constant_s, bp.std)
        elif b.name == "odometry_scales":
            cfg[C_ODO : C_ODO_RW + 1] = (b.index, bp.rw_var_per_m)
        elif b.name == "beacon_error":
            sxy, sth = getattr(b, "slow_std", (0.0, 0.0))  # set by the block's prior
            cfg[C_BE : C_BE_OFFSET_RW + 1] = (
                b.index, bp.corr_length_m, sxy, sth, bp.offset_rw_var_s
            )  # fmt: skip
    return cfg


@njit(cache=True)
def _wrap(a):
    return (a + math.pi) % TWO_PI - math.pi


@njit(cache=True)
def _mul_into(out, A, B, b_transposed):
    """out <- A B (A B^T when ``b_transposed``): loops, not BLAS, for the few-by-few
    matrices of one step, where a BLAS call costs more than the arithmetic."""
    if b_transposed:
        for r in range(out.shape[0]):
            for c in range(out.shape[1]):
                acc = 0.0
                for k in range(A.shape[1]):
                    acc += A[r, k] * B[c, k]
                out[r, c] = acc
    else:
        for r in range(out.shape[0]):
            for c in range(out.shape[1]):
                acc = 0.0
                for k in range(A.shape[1]):
                    acc += A[r, k] * B[k, c]
                out[r, c] = acc


@njit(cache=True)
def _add_outer(M, w, a, b):
    """M <- M + w a b^T in place: one sigma point's weighted share of a spread."""
    for r in range(a.shape[0]):
        for c in range(b.shape[0]):
            M[r, c] += w * a[r] * b[c]


@njit(cache=True)
def angle_mean(w, a):
    """The weighted circular mean of the angles ``a`` (rad): atan2 of the weighted sums
    of their sines and cosines."""
    sn = cs = 0.0
    for j in range(a.shape[0]):
        sn += w[j] * math.sin(a[j])
        cs += w[j] * math.cos(a[j])
    return math.atan2(sn, cs)


@njit(cache=True)
def motion_noise(Q, cfg, dt, dP, c, s, q_th):
    """Q's pose and bias entries (:func:`~indoorloc.fusion.ekf.models.process_noise`):
    along/cross-track travel noise for travel ``dP`` along the mid-point heading (cos
    ``c``, sin ``s``) rotated to the room, heading noise ``q_th`` entering x and y
    through the mid-point (d(x, y)/d(heading) = (-dy/2, dx/2)), the bias random walk."""
    gx, gy = -0.5 * dP * s, 0.5 * dP * c
    qa = cfg[C_TRAVEL_M] * abs(dP) + (cfg[C_TRAVEL_S] * dt if dP != 0.0 else 0.0)
    ql = cfg[C_LATERAL_M] * abs(dP)
    Q[0, 0] = qa * c * c + ql * s * s + q_th * gx * gx
    Q[0, 1] = Q[1, 0] = (qa - ql) * c * s + q_th * gx * gy
    Q[0, 2] = Q[2, 0] = q_th * gx
    Q[1, 1] = qa * s * s + ql * c * c + q_th * gy * gy
    Q[1, 2] = Q[2, 1] = q_th * gy
    Q[2, 2] = q_th
    Q[3, 3] = cfg[C_BIAS_RW] * dt


@njit(cache=True)
def predict(x, P, F, Q, A, cfg, dt, dP, w, gyro, q_th):
    """One prediction in place: the blocks' inputs, the mid-point unicycle step with the
    gyro model (Eq. 3-7, 9-11: :func:`~indoorloc.fusion.ekf.models.unicycle_step`), its
    noise (:func:`~indoorloc.fusion.ekf.models.process_noise`), each block's dynamics,
    then P <- F P F^T + Q. ``F`` is left holding the step's Jacobian (the smoother reads
    it); ``Q`` and ``A`` are scratch (n, n)."""
    n = x.shape[0]
    i_gs, i_odo, i_be = int(cfg[C_GS]), int(cfg[C_ODO]), int(cfg[C_BE])
    dP_in, w_in = dP, w
    if i_odo >= 0:  # odometry_scales: travel k_v dP, the wheels' turn k_w w
        dP_in = x[i_odo] * dP
        if not gyro:
            w_in = x[i_odo + 1] * w
    th, bias = x[2], x[3]
    sc = x[4] if i_gs >= 0 else 0.0
    if gyro:  # heading increment (w - b) / (1 + s) dt and its derivatives by b and s
        k = 1.0 / (1.0 + sc)
        rate = (w_in - bias) * k
        dth, f_b, f_s = rate * dt, -dt * k, -rate * dt * k
    else:
        dth, f_b, f_s = w_in * dt, 0.0, 0.0
    m = th + 0.5 * dth
    c, s = math.cos(m), math.sin(m)
    dx, dy = dP_in * c, dP_in * s
    gx, gy = -0.5 * dy, 0.5 * dx  # d(x, y) / d(heading increment)
    for r in range(n):
        for q in range(n):
            F[r, q] = 0.0
            Q[r, q] = 0.0
        F[r, r] = 1.0
    F[0, 2], F[1, 2] = -dy, dx
    F[0, 3], F[1, 3], F[2, 3] = gx * f_b, gy * f_b, f_b
    th_new = _wrap(th + dth)
    if i_gs >= 0:  # Eq. 11: a Gauss-Markov scale error, the fifth state
        phi = math.exp(-dt / cfg[C_GS_TAU])
        F[0, 4], F[1, 4], F[2, 4], F[4, 4] = gx * f_s, gy * f_s, f_s, phi
        x[4] = phi * sc
        Q[4, 4] = cfg[C_GS_STD] ** 2 * (1.0 - phi * phi)
    motion_noise(Q, cfg, dt, dP_in, c, s, q_th)
    if i_odo >= 0:
        i = i_odo
        mo = th + 0.5 * _wrap(th_new - th)
        F[0, i], F[1, i] = dP * math.cos(mo), dP * math.sin(mo)  # d(x, y)/d k_v
        if not gyro:  # the turn k_w w dt enters like heading noise
            F[0, i + 1], F[1, i + 1], F[2, i + 1] = gx * w * dt, gy * w * dt, w * dt
        Q[i, i] = Q[i + 1, i + 1] = cfg[C_ODO_RW] * abs(dP)
    if i_be >= 0:  # slow errors decay with travel, offsets walk slowly
        i = i_be
        phi = math.exp(-abs(dP) / cfg[C_BE_CORR])
        for j in range(3):
            F[i + j, i + j] = phi
            x[i + j] *= phi
        Q[i, i] = Q[i + 1, i + 1] = cfg[C_BE_SXY] ** 2 * (1.0 - phi * phi)
        Q[i + 2, i + 2] = cfg[C_BE_STH] ** 2 * (1.0 - phi * phi)
        for j in range(3, 6):
            Q[i + j, i + j] = cfg[C_BE_OFFSET_RW] * dt
    x[0], x[1], x[2] = x[0] + dx, x[1] + dy, th_new
    _mul_into(A, F, P, False)  # P <- F P F^T + Q
    _mul_into(P, A, F, True)
    for r in range(n):
        for q in range(n):
            P[r, q] += Q[r, q]


@njit(cache=True)
def heading_input(cfg, t, dt, dP, w_wheels, still, bias, w_gyro, t_gyro):
    """The heading input of one step: (gyro?, rate, its variance q_th). At standstill no
    turn; with a gyro sample younger than ``gyro_timeout_s`` its raw rate (the bias is
    the filter's, Eq. 9); else the wheels' yaw rate (Eq. 7-8)."""
    if still:
        return False, 0.0, 0.0
    if not math.isnan(w_gyro) and t - t_gyro <= cfg[C_GYRO_TIMEOUT]:
        return True, w_gyro, (cfg[C_GYRO_RATE] + cfg[C_GYRO_SCALE_RAD] * abs(w_gyro - bias)) * dt
    q = cfg[C_WHEEL_M] * abs(dP) + cfg[C_WHEEL_RAD] * abs(w_wheels * dt) + cfg[C_WHEEL_S] * dt
    return False, w_wheels, q


@njit(cache=True)
def dead_reckon(odo, t, dt, dP, w, gyro, bias):
    """The dead-reckoned track ``odo`` (t, x, y, theta) one step on, in place: the
    prediction's increments, free of update jumps (for fixes stamped late)."""
    dth = (w - bias) * dt if gyro else w * dt
    m = odo[3] + 0.5 * dth
    odo[1] += dP * math.cos(m)
    odo[2] += dP * math.sin(m)
    odo[0], odo[3] = t, odo[3] + dth


@njit(cache=True)
def sigma_points(x, P, W):
    """Van der Merwe's scaled sigma points of (x, P), (2n + 1, n), as filterpy's
    ``MerweScaledSigmaPoints`` with the UKF's hooks makes them: x, then x plus and minus
    each row of the upper Cholesky factor of (lambda + n) P (``W[2, 0]``), the heading
    wrapped."""
    n = x.shape[0]
    L = np.zeros((n, n))  # Cholesky factor of (lambda + n) P, lower
    for i in range(n):
        for j in range(i + 1):
            acc = W[2, 0] * P[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            L[i, j] = math.sqrt(acc) if i == j else acc / L[j, j]
    sig = np.empty((2 * n + 1, n))
    for i in range(n):
        sig[0, i] = x[i]
    for k in range(n):  # column k of L is row k of the upper factor filterpy uses
        for i in range(n):
            sig[k + 1, i] = x[i] + L[i, k]
            sig[n + k + 1, i] = x[i] - L[i, k]
        sig[k + 1, 2] = _wrap(sig[k + 1, 2])
        sig[n + k + 1, 2] = _wrap(sig[n + k + 1, 2])
    return sig


@njit(cache=True)
def ukf_predict(x, P, Q, W, cfg, dt, dP, w, gyro, q_th):
    """The UKF's prediction in place (state of 4, no blocks): the :func:`sigma_points`
    of (x, P) (``W`` rows: Wm, Wc, and lambda + n in ``W[2, 0]``), each moved by the
    mid-point unicycle step (:func:`~indoorloc.fusion.ekf.models.unicycle_mean`), their
    circular mean and wrapped spread, plus Q (:func:`motion_noise` at the mean's
    mid-point heading)."""
    n = 4
    sig = sigma_points(x, P, W)
    mean = np.zeros(n)
    for j in range(2 * n + 1):
        th = sig[j, 2]
        dth = (w - sig[j, 3]) * dt if gyro else w * dt
        m = th + 0.5 * dth
        sig[j, 0] += dP * math.cos(m)
        sig[j, 1] += dP * math.sin(m)
        sig[j, 2] = _wrap(th + dth)
        for i in range(n):
            mean[i] += W[0, j] * sig[j, i]
    mean[2] = angle_mean(W[0], sig[:, 2])
    th0 = x[2]  # Q at the mean's mid-point heading, as process_noise takes it
    dth0 = (w - x[3]) * dt if gyro else w * dt
    mid = th0 + 0.5 * _wrap(_wrap(th0 + dth0) - th0)
    for i in range(n):
        for j in range(n):
            Q[i, j] = 0.0
    motion_noise(Q, cfg, dt, dP, math.cos(mid), math.sin(mid), q_th)
    Pn = Q.copy()
    d = np.empty(n)
    for j in range(2 * n + 1):
        for i in range(n):
            d[i] = sig[j, i] - mean[i]
        d[2] = _wrap(d[2])
        _add_outer(Pn, W[1, j], d, d)
    for r in range(n):
        x[r] = mean[r]
        for c in range(n):
            P[r, c] = 0.5 * (Pn[r, c] + Pn[c, r])


@njit(cache=True)
def ukf_update(x, P, sig, sig_h, z, R, W, angles, gate):
    """Gated unscented update in place, as filterpy's ``UnscentedKalmanFilter.update``
    with the UKF's hooks: ``sig`` (2n + 1, n) the :func:`sigma_points` of (x, P),
    ``sig_h`` (2n + 1, m) their predicted measurements, ``angles`` (m,) which of the m
    components are angles (circular mean, wrapped residuals). zp and S = R + the
    weighted spread of ``sig_h``; Pxz the cross spread about x; K = Pxz S^-1; then
    x <- x + K (z - zp) (heading wrapped), P <- P - K S K^T (symmetrised). Returns the
    NIS; x and P change only when it is inside ``gate``."""
    n, m, ns = x.shape[0], z.shape[0], sig.shape[0]
    zp = np.zeros(m)
    for c in range(m):
        if angles[c]:
            zp[c] = angle_mean(W[0], sig_h[:, c])
        else:
            for j in range(ns):
                zp[c] += W[0, j] * sig_h[j, c]
    S = R.copy()
    Pxz = np.zeros((n, m))
    dz, dx = np.empty(m), np.empty(n)
    for j in range(ns):
        for c in range(m):
            dz[c] = _wrap(sig_h[j, c] - zp[c]) if angles[c] else sig_h[j, c] - zp[c]
        for i in range(n):
            dx[i] = sig[j, i] - x[i]
        dx[2] = _wrap(dx[2])
        _add_outer(S, W[1, j], dz, dz)
        _add_outer(Pxz, W[1, j], dx, dz)
    y = np.empty(m)
    for c in range(m):
        y[c] = _wrap(z[c] - zp[c]) if angles[c] else z[c] - zp[c]
    Sinv = _inverse(S)
    nis = 0.0
    for r in range(m):
        for c in range(m):
            nis += y[r] * Sinv[r, c] * y[c]
    if not nis <= gate:
        return nis
    K, KS, KSK = np.empty((n, m)), np.empty((n, m)), np.empty((n, n))
    _mul_into(K, Pxz, Sinv, False)
    _mul_into(KS, K, S, False)
    _mul_into(KSK, KS, K, True)
    for r in range(n):
        acc = 0.0
        for c in range(m):
            acc += K[r, c] * y[c]
        x[r] += acc
    x[2] = _wrap(x[2])
    for r in range(n):
        for c in range(r + 1):
            P[r, c] = P[c, r] = 0.5 * ((P[r, c] - KSK[r, c]) + (P[c, r] - KSK[c, r]))
    return nis


@njit(cache=True)
def advance_run(x, P, F, Q, A, cfg, W, t, dt, dP, w_wheels, travel, stepped, still,
                w_gyro, t_gyro, odo, rows, track, rec_x, rec_P, rec_F):  # fmt: skip
    """Predict through a run of motion messages at times ``t`` (the motion input's
    steps ``dt``, ``dP``, ``w_wheels``, ``travel``, ``still``; ``stepped`` False where no
    time passed) and write each message's estimate row (x, y, theta, the six entries of
    P's pose block) into ``rows``: the EKF's :func:`predict`, or with sigma-point
    weights ``W`` (not empty) the UKF's :func:`ukf_predict`. ``odo`` (t, x, y, theta)
    is the dead-reckoned track, each step's end written to ``track``. With ``rec_x``
    (n, 2, n_state), ``rec_P`` (n, 2, n_state, n_state) and ``rec_F`` not empty, each
    step's state before and after and its Jacobian are recorded (for the smoother).
    Returns the travel of the run (summed in order)."""
    total = 0.0
    for k in range(t.shape[0]):
        if stepped[k]:
            total += travel[k]
            gyro, w, q_th = heading_input(
                cfg, t[k], dt[k], dP[k], w_wheels[k], still[k], x[3], w_gyro, t_gyro
            )
            dead_reckon(odo, t[k], dt[k], dP[k], w, gyro, x[3])
            record = rec_x.shape[0] > 0
            if record:
                rec_x[k, 0], rec_P[k, 0] = x, P
            if W.shape[1]:
                ukf_predict(x, P, Q, W, cfg, dt[k], dP[k], w, gyro, q_th)
            else:
                predict(x, P, F, Q, A, cfg, dt[k], dP[k], w, gyro, q_th)
            if record:
                rec_x[k, 1], rec_P[k, 1], rec_F[k] = x, P, F
        track[k, :] = odo
        rows[k, 0], rows[k, 1], rows[k, 2] = x[0], x[1], x[2]
        rows[k, 3], rows[k, 4], rows[k, 5] = P[0, 0], P[0, 1], P[0, 2]
        rows[k, 6], rows[k, 7], rows[k, 8] = P[1, 1], P[1, 2], P[2, 2]
    return total


@njit(cache=True)
def rts_backward(post_x, post_P, F, prior_x, prior_P, out):
    """The Rauch-Tung-Striebel recursion backwards over steps 0..N-1 (Bar-Shalom et al.
    2001, Sec. 8.6): ``post_*[j]`` the filter's estimate at step j's end time,
    ``F[j]``, ``prior_*[j]`` step j's Jacobian and prediction; the heading wrapped in
    every difference. Writes (x, y, theta, the six entries of the pose block of P) of
    each smoothed step into ``out``."""
    n_steps = post_x.shape[0]
    xs, Ps = post_x[n_steps - 1].copy(), post_P[n_steps - 1].copy()
    for j in range(n_steps - 1, -1, -1):
        if j < n_steps - 1:
            Pp = np.ascontiguousarray(prior_P[j + 1])
            C = np.ascontiguousarray(np.linalg.solve(Pp, F[j + 1] @ post_P[j]).T)
            d = xs - prior_x[j + 1]
            d[2] = _wrap(d[2])
            xs = post_x[j] + C @ d
            xs[2] = _wrap(xs[2])
            Ps = post_P[j] + C @ (Ps - Pp) @ np.ascontiguousarray(C.T)
            Ps = 0.5 * (Ps + Ps.T)
        out[j, 0], out[j, 1], out[j, 2] = xs[0], xs[1], xs[2]
        out[j, 3], out[j, 4], out[j, 5] = Ps[0, 0], Ps[0, 1], Ps[0, 2]
        out[j, 6], out[j, 7], out[j, 8] = Ps[1, 1], Ps[1, 2], Ps[2, 2]


@njit(cache=True)
def _inverse(S):
    m = S.shape[0]
    out = np.empty_like(S)
    if m == 1:
        out[0, 0] = 1.0 / S[0, 0]
    elif m == 2:
        a, b, c, d = S[0, 0], S[0, 1], S[1, 0], S[1, 1]
        det = a * d - b * c
        out[0, 0], out[0, 1], out[1, 0], out[1, 1] = d / det, -b / det, -c / det, a / det
    else:  # 3x3 by cofactors
        a, b, c = S[0, 0], S[0, 1], S[0, 2]
        d, e, f = S[1, 0], S[1, 1], S[1, 2]
        g, h, i = S[2, 0], S[2, 1], S[2, 2]
        A_, B_, C_ = e * i - f * h, f * g - d * i, d * h - e * g
        det = a * A_ + b * B_ + c * C_
        out[0, 0], out[0, 1], out[0, 2] = A_ / det, (c * h - b * i) / det, (b * f - c * e) / det
        out[1, 0], out[1, 1], out[1, 2] = B_ / det, (a * i - c * g) / det, (c * d - a * f) / det
        out[2, 0], out[2, 1], out[2, 2] = C_ / det, (b * g - a * h) / det, (a * e - b * d) / det
    return out


@njit(cache=True)
def update(x, P, innov, H, R, gate):
    """Gated Joseph-form update in place (innovation ``innov``, angles wrapped; 1 to 3
    rows): returns the NIS; x and P change only when it is inside ``gate``. Loops, not
    BLAS: at this size a call costs more than the arithmetic."""
    n, m = x.shape[0], innov.shape[0]
    PHt, S = np.empty((n, m)), np.empty((m, m))
    _mul_into(PHt, P, H, True)
    _mul_into(S, H, PHt, False)
    for r in range(m):
        for c in range(m):
            S[r, c] += R[r, c]
    Sinv = _inverse(S)
    nis = 0.0
    for r in range(m):
        for c in range(m):
            nis += innov[r] * Sinv[r, c] * innov[c]
    if not nis <= gate:
        return nis
    K, KR = np.empty((n, m)), np.empty((n, m))
    IKH, A, Pn, KRK = np.empty((n, n)), np.empty((n, n)), np.empty((n, n)), np.empty((n, n))
    _mul_into(K, PHt, Sinv, False)
    _mul_into(IKH, K, H, False)  # then I - K H
    for r in range(n):
        for c in range(n):
            IKH[r, c] = (1.0 if r == c else 0.0) - IKH[r, c]
    _mul_into(KR, K, R, False)
    _mul_into(A, IKH, P, False)  # (I - K H) P
    _mul_into(Pn, A, IKH, True)  # A (I - K H)^T
    _mul_into(KRK, KR, K, True)  # K R K^T
    for r in range(n):
        for c in range(n):
            Pn[r, c] += KRK[r, c]
    for r in range(n):
        acc = 0.0
        for k in range(m):
            acc += K[r, k] * innov[k]
        x[r] += acc
        for c in range(n):
            P[r, c] = 0.5 * (Pn[r, c] + Pn[c, r])
    x[2] = _wrap(x[2])
    return nis
