"""Chapter "Filtering, from Bayes to particles": the chapter's examples, on this robot.

A corridor (1-D): the Pioneer drives at the thesis's 0.1 m/s (Sec. 4.9.2) down a
corridor with one Northstar projector on its ceiling. The wheels report the travel of
every second with the EKF's own noise per metre (:class:`~indoorloc.fusion.ekf.EKFParams`),
and the detector gives a position fix once a second while it is inside the projector's
good field (:attr:`~indoorloc.fusion.ekf.BeaconNoise.knee_m`). One run is filtered on
a grid (the Bayes filter, ``filterpy.discrete_bayes``), by a scalar Kalman filter
(``filterpy.kalman.predict`` / ``update``) and, with the tyre scale as a second state,
by the multivariate filter (``filterpy.kalman.KalmanFilter``).

In the plane: the prior pushed through one step of the EKF's motion model
(:func:`propagate_prior`, the EKF against the UKF's sigma points against samples), the
particle filter's belief over time (:func:`particle_snapshots`), and
:func:`written_jacobians`, the chapter's printed Jacobians checked against the library.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from filterpy import discrete_bayes
from filterpy.kalman import KalmanFilter, unscented_transform
from filterpy.kalman import predict as kf_predict
from filterpy.kalman import update as kf_update

from ..fusion.ekf import BeaconNoise, EKFParams, beacon_model, landmark_model, unicycle_step
from ..fusion.ekf import process_noise as ekf_process_noise

__all__ = [
    "PLANE_RUNS",
    "Corridor",
    "CorridorRun",
    "corridor_run",
    "grid_bayes",
    "kalman_1d",
    "motion_kernel",
    "particle_snapshots",
    "plane_filters",
    "propagate_prior",
    "tyre_scale_kf",
    "written_jacobians",
]

_EKF, _BEACON = EKFParams(), BeaconNoise()


@dataclass(frozen=True)
class Corridor:
    """The 1-D example: a corridor, one projector, the robot's own noise levels."""

    length_m: float = 12.0
    start_m: float = 0.5
    """Middle of where the robot is put down."""
    start_width_m: float | None = 1.0
    """The robot is put down anywhere in this stretch (a uniform prior); None: on a
    surveyed mark, known to :attr:`start_std_m`."""
    start_std_m: float = _EKF.initial_xy_std_m
    """The surveyed start pose's spread (the EKF's: 2 cm)."""
    speed_m_s: float = 0.1
    """The thesis's driving speed (Sec. 4.9.2)."""
    step_s: float = 1.0
    """One wheel reading and at most one fix per step."""
    steps: int = 105
    projector_m: float = 7.0
    """Corridor position under the middle of the projector's two spots."""
    reach_m: float = _BEACON.knee_m
    """Fixes only this close to the projector: its good field (thesis: 1.8 m)."""
    fix_std_m: float = _BEACON.xy_std_m
    """A fix's standard deviation inside the good field (thesis: 6 cm)."""
    travel_var_m2_per_m: float = _EKF.travel_var_m2_per_m
    """Along-track variance per metre of travel (the EKF's: 2 cm after 1 m)."""
    tyre_scale: float = 1.0
    """True travel / the wheels' reading: 1 for calibrated wheels."""
    cell_m: float = 0.005
    """Grid cell of the Bayes filter."""


@dataclass(frozen=True)
class CorridorRun:
    """A drive down the corridor: the truth, the wheel readings and the fixes."""

    corridor: Corridor
    t_s: np.ndarray
    """(n + 1,) time of each step's end (0 at the start)."""
    x_true_m: np.ndarray
    """(n + 1,) true position."""
    travel_m: np.ndarray
    """(n,) the wheels' travel reading of each step."""
    fix_m: np.ndarray
    """(n + 1,) the beacon fix at each time, NaN where there is none."""


def corridor_run(corridor: Corridor | None = None, seed: int = 0) -> CorridorRun:
    """Draw a run from the corridor's model.

    ``x[k+1] = x[k] + c u[k] + w[k]``, ``w ~ N(0, q |u|)`` with ``u`` the wheels' reading
    (the nominal 0.1 m of travel each second, scaled by 1 / c), ``c`` the tyre scale;
    ``z[k] = x[k] + v``, ``v ~ N(0, r)`` within reach of the projector.
    """
    c = corridor or Corridor()
    rng = np.random.default_rng(seed)
    n = c.steps
    u = np.full(n, c.speed_m_s * c.step_s / c.tyre_scale)
    w = rng.normal(0.0, 1.0, n) * np.sqrt(c.travel_var_m2_per_m * np.abs(u))
    x = np.empty(n + 1)
    if c.start_width_m is None:
        x[0] = c.start_m + rng.normal(0.0, c.start_std_m)
    else:
        x[0] = c.start_m + c.start_width_m * (rng.random() - 0.5)
    x[1:] = x[0] + np.cumsum(c.tyre_scale * u + w)
    z = x + rng.normal(0.0, c.fix_std_m, n + 1)
    z[np.abs(x - c.projector_m) > c.reach_m] = np.nan
    z[0] = np.nan  # the start is the prior, not a fix
    return CorridorRun(c, np.arange(n + 1) * c.step_s, x, u, z)


def _gaussian(x, mean, var):
    return np.exp(-0.5 * (x - mean) ** 2 / var) / math.sqrt(2.0 * math.pi * var)


def motion_kernel(travel_m: float, var_m2: float, cell_m: float) -> tuple[int, np.ndarray]:
    """The motion model on a grid: a whole-cell shift and the kernel of what is left.

    ``travel_m`` = ``offset * cell_m + f``; the kernel is N(f, var_m2) sampled at whole
    cells out to five standard deviations (odd length, centred on no shift), normalised.
    """
    offset = round(travel_m / cell_m)
    frac = travel_m - offset * cell_m
    half = max(1, math.ceil((5.0 * math.sqrt(var_m2) + abs(frac)) / cell_m))
    j = np.arange(-half, half + 1) * cell_m
    kernel = _gaussian(j, frac, max(var_m2, 1e-4 * cell_m**2))
    return offset, kernel / kernel.sum()


def grid_bayes(run: CorridorRun) -> dict:
    """The Bayes filter on a grid of :attr:`Corridor.cell_m` over the corridor.

    Predict: shift by the wheels' travel and convolve with the motion noise
    (``discrete_bayes.predict``); update: multiply by the fix's likelihood and normalise
    (``discrete_bayes.update``). Returns the cell centres, the belief after each step's
    prediction (``prior``) and after its update (``posterior``, the prior where there
    was no fix), and their mean and standard deviation.
    """
    c = run.corridor
    cells = (np.arange(round(c.length_m / c.cell_m)) + 0.5) * c.cell_m
    if c.start_width_m is None:
        belief = _gaussian(cells, c.start_m, c.start_std_m**2)
    else:
        belief = (np.abs(cells - c.start_m) <= 0.5 * c.start_width_m).astype(float)
    belief /= belief.sum()
    priors, posts = [belief], [belief]
    for k, u in enumerate(run.travel_m):
        offset, kernel = motion_kernel(u, c.travel_var_m2_per_m * abs(u), c.cell_m)
        prior = discrete_bayes.predict(belief, offset, kernel, mode="constant")
        z = run.fix_m[k + 1]
        belief = (
            prior
            if np.isnan(z)
            else discrete_bayes.update(_gaussian(cells, z, c.fix_std_m**2), prior)
        )
        priors.append(prior)
        posts.append(belief)
    prior, post = np.array(priors), np.array(posts)
    mean = post @ cells
    std = np.sqrt(np.maximum(post @ cells**2 - mean**2, 0.0))
    return {"cells_m": cells, "prior": prior, "posterior": post, "mean_m": mean, "std_m": std}


def _start_var(c: Corridor) -> float:
    """Variance of the start: the uniform stretch's (width^2 / 12), or the mark's."""
    return c.start_std_m**2 if c.start_width_m is None else c.start_width_m**2 / 12.0


def kalman_1d(run: CorridorRun) -> dict:
    """The scalar Kalman filter on the same run, started from the prior's mean and
    variance: ``x += u``, ``P += q |u|`` to predict;
    ``K = P / (P + r)``, ``x += K (z - x)``, ``P = (1 - K) P`` to update.

    Returns the mean and standard deviation after every step, and the gain (NaN
    without a fix).
    """
    c = run.corridor
    x, P = c.start_m, _start_var(c)
    r = c.fix_std_m**2
    means, stds, gains = [x], [math.sqrt(P)], [math.nan]
    for k, u in enumerate(run.travel_m):
        x, P = kf_predict(x, P, u=u, Q=c.travel_var_m2_per_m * abs(u))
        z, K = run.fix_m[k + 1], math.nan
        if not np.isnan(z):
            x, P, _, K, _, _ = kf_update(x, P, z, r, return_all=True)
        means.append(float(np.squeeze(x)))
        stds.append(math.sqrt(float(np.squeeze(P))))
        gains.append(float(np.squeeze(K)))
    return {"mean_m": np.array(means), "std_m": np.array(stds), "gain": np.array(gains)}


def tyre_scale_kf(run: CorridorRun, scale_std: float = 0.05) -> dict:
    """The multivariate filter: position and tyre scale, ``[x, c]``.

    ``F = [[1, u], [0, 1]]`` (the travel is ``c u``, linear in the state for a known
    reading ``u``), ``Q = diag(q |u|, 0)``, ``H = [1, 0]``; the scale starts at 1 with a
    standard deviation ``scale_std``. Returns the state's mean and standard deviation
    after every step (columns x, c) and the correlation of x and c.
    """
    c = run.corridor
    kf = KalmanFilter(dim_x=2, dim_z=1)
    kf.x = np.array([c.start_m, 1.0])
    kf.P = np.diag([_start_var(c), scale_std**2])
    kf.H = np.array([[1.0, 0.0]])
    kf.R = np.array([[c.fix_std_m**2]])
    means, stds, corr = [kf.x.copy()], [np.sqrt(np.diag(kf.P))], [0.0]
    for k, u in enumerate(run.travel_m):
        kf.F = np.array([[1.0, u], [0.0, 1.0]])
        kf.Q = np.diag([c.travel_var_m2_per_m * abs(u), 0.0])
        kf.predict()
        if not np.isnan(run.fix_m[k + 1]):
            kf.update(run.fix_m[k + 1])
        means.append(kf.x.copy())
        stds.append(np.sqrt(np.diag(kf.P)))
        corr.append(kf.P[0, 1] / math.sqrt(kf.P[0, 0] * kf.P[1, 1]))
    return {"mean": np.array(means), "std": np.array(stds), "corr": np.array(corr)}


def propagate_prior(
    theta_std_rad: float = math.radians(30.0),
    travel_m: float = 1.0,
    xy_std_m: float = _EKF.initial_xy_std_m,
    samples: int = 4000,
    seed: int = 0,
) -> dict:
    """One step of the EKF's motion model (:func:`unicycle_step`, straight ahead by
    ``travel_m``) applied to a prior with a wide heading: three answers for the new mean
    and covariance of (x, y), without the step's own noise.

    ``samples``: every draw of the prior moved by the model (the truth, up to sampling);
    ``ekf``: the linearisation, ``f(mean)`` and ``F P F^T``; ``ukf``: the
    :class:`~indoorloc.fusion.ukf.UKF`'s own sigma points through the model, recombined
    with its weights and circular heading mean.
    """
    from ..fusion.ukf import UKF, _state_mean, _state_residual

    x0 = np.array([0.0, 0.0, 0.0, 0.0])
    P0 = np.diag([xy_std_m**2, xy_std_m**2, theta_std_rad**2, _EKF.initial_bias_std_rad_s**2])

    def step(s):
        return unicycle_step(s, 1.0, travel_m, 0.0, False)[0]

    draws = np.random.default_rng(seed).multivariate_normal(x0, P0, samples)
    moved = np.array([step(s) for s in draws])
    x1, F, _ = unicycle_step(x0, 1.0, travel_m, 0.0, False)
    points = UKF().kf.points_fn
    sigmas = points.sigma_points(x0, P0)
    sig_f = np.array([step(s) for s in sigmas])
    m_u, P_u = unscented_transform(sig_f, points.Wm, points.Wc, None, _state_mean, _state_residual)
    return {
        "samples": moved[:, :2],
        "sigma_points": sig_f[:, :2],
        "samples_mean": moved[:, :2].mean(axis=0),
        "samples_cov": np.cov(moved[:, :2].T),
        "ekf_mean": x1[:2],
        "ekf_cov": (F @ P0 @ F.T)[:2, :2],
        "ukf_mean": m_u[:2],
        "ukf_cov": P_u[:2, :2],
    }


def particle_snapshots(log, times_s, params=None) -> list[dict]:
    """Run the :class:`~indoorloc.fusion.pf.ParticleFilter` over ``log`` and copy its
    particles at (the first message at or after) each of ``times_s``.

    Returns one dict per time: t_s, particles (N, 3), and the true pose then.
    """
    from ..fusion.base import make, replay_order, start_pose

    pf = make("pf", log, **({"params": params} if params else {}))
    t0, p0 = start_pose(log)
    pf.start(t0, p0)
    gt = log.ground_truth
    want = sorted(float(t) for t in times_s)
    out = []

    def snap(t):
        truth = [np.interp(t, gt.t, gt[c]) for c in ("x", "y")]
        th = np.interp(t, gt.t, np.unwrap(gt.theta))
        out.append({"t_s": t, "particles": pf.particles.copy(), "truth": (*truth, th)})

    if want and want[0] <= t0:
        snap(t0)
        want.pop(0)
    for msg in log.messages(replay_order(pf)):
        if not want:
            break
        pf.process(msg)
        if msg.stream == "beacon" and msg.t_s >= want[0]:
            snap(msg.t_s)
            want.pop(0)
    return out


def _numeric_jacobian(fun, x, angle: int, eps: float = 1e-6) -> np.ndarray:
    """Central differences of ``fun`` at ``x``; output ``angle`` is wrapped."""
    cols = []
    for i in range(len(x)):
        e = np.zeros(len(x))
        e[i] = eps
        d = np.subtract(fun(x + e), fun(x - e))
        d[angle] = math.remainder(d[angle], 2.0 * math.pi)
        cols.append(d / (2.0 * eps))
    return np.array(cols).T


def _printed_vs_library(x, dt, dP, w, mount, lm) -> dict[str, float]:
    """One case of :func:`written_jacobians`: the printed matrices typed from the page."""
    p = _EKF
    th, b = x[2], x[3]
    # motion (eq-ekf-motion, eq-ekf-F): mid-point heading m = theta + (w - b) dt / 2
    m = th + 0.5 * (w - b) * dt
    sm, cm = math.sin(m), math.cos(m)
    F = np.array(
        [
            [1, 0, -dP * sm, 0.5 * dP * dt * sm],
            [0, 1, dP * cm, -0.5 * dP * dt * cm],
            [0, 0, 1, -dt],
            [0, 0, 0, 1],
        ]
    )
    x_new, F_lib, g_lib = unicycle_step(x, dt, dP, w, True)
    F_num = _numeric_jacobian(lambda s_: unicycle_step(s_, dt, dP, w, True)[0], x, angle=2)
    # process noise (eq-ekf-Q)
    q_th = (p.gyro_rate_var_rad2_s + p.gyro_scale_var_per_rad * abs(w - b)) * dt
    G = np.array([[cm, -sm], [sm, cm], [0, 0], [0, 0]])
    g = np.array([-0.5 * dP * sm, 0.5 * dP * cm, 1.0, 0.0])
    Q = G @ np.diag([p.travel_var_m2_per_m, p.lateral_var_m2_per_m]) @ G.T * abs(dP)
    Q = Q + q_th * np.outer(g, g)
    Q[3, 3] += p.bias_rw_var_rad2_s3 * dt
    Q_lib = ekf_process_noise(p, x, x_new, dt, dP, q_th, g_lib)
    # beacon through the mount (eq-ekf-beacon)
    mx, my, _ = mount
    s, c = math.sin(th), math.cos(th)
    a, bb = -s * mx - c * my, c * mx - s * my  # d(sensor x, y) / d theta
    H_b = np.array([[1, 0, a, 0], [0, 1, bb, 0], [0, 0, 1, 0]])
    H_b_num = _numeric_jacobian(lambda s_: np.array(beacon_model(s_, mount)[0]), x, angle=2)
    # landmark range and bearing from the mounted sensor (eq-ekf-landmark)
    dx = lm[0] - (x[0] + c * mx - s * my)
    dy = lm[1] - (x[1] + s * mx + c * my)
    q = dx * dx + dy * dy
    r = math.sqrt(q)
    H_l = np.array(
        [
            [-dx / r, -dy / r, -(dx * a + dy * bb) / r, 0],
            [dy / q, -dx / q, (dy * a - dx * bb) / q - 1, 0],
        ]
    )
    H_l_num = _numeric_jacobian(lambda s_: np.array(landmark_model(s_, mount, lm)[0]), x, angle=1)
    pairs = {
        "F": (F, F_lib),
        "F_numeric": (F, F_num),
        "Q": (Q, Q_lib),
        "g": (g, g_lib),
        "H_beacon": (H_b, beacon_model(x, mount)[1]),
        "H_beacon_numeric": (H_b, H_b_num),
        "H_landmark": (H_l, landmark_model(x, mount, lm)[1]),
        "H_landmark_numeric": (H_l, H_l_num),
    }
    return {k: float(np.abs(u - v).max()) for k, (u, v) in pairs.items()}


def written_jacobians(rng: np.random.Generator, cases: int = 50) -> dict[str, float]:
    """The chapter's printed equations, typed from the page, against the library.

    For random states, inputs, mounts and landmarks: the largest absolute difference of
    the printed F, g, beacon H and landmark H from the library's own Jacobians
    (:func:`unicycle_step`, :func:`beacon_model`, :func:`landmark_model`) and from central
    finite differences of the library's means (``*_numeric``); and of the printed Q from
    :func:`~indoorloc.fusion.ekf.process_noise`.
    """
    worst: dict[str, float] = {}
    for _ in range(cases):
        x = np.array([*rng.uniform(-2, 2, 2), rng.uniform(-math.pi, math.pi), rng.normal(0, 0.01)])
        dt, dP, w = rng.uniform(0.01, 0.2), rng.uniform(-0.05, 0.05), rng.uniform(-1, 1)
        mount = (rng.uniform(-0.2, 0.2), rng.uniform(-0.1, 0.1), rng.uniform(-math.pi, math.pi))
        lm = tuple(rng.uniform(-3, 3, 2))
        for k, v in _printed_vs_library(x, dt, dP, w, mount, lm).items():
            worst[k] = max(worst.get(k, 0.0), v)
    return worst


PLANE_RUNS = {
    "EKF": ("ekf", None),
    "EKF, predictions only": ("ekf", ("wheels", "gyro")),
    "UKF": ("ukf", None),
}
"""The 2-D runs of the chapter: name -> (method, streams it reads; None: all)."""


def plane_filters(log, runs: dict | None = None) -> dict:
    """Each of ``runs`` (:data:`PLANE_RUNS`) over a 2-D ``log``, scored against its truth.

    Returns the estimates; per run :func:`~indoorloc.evaluation.evaluate` plus the RPE
    over 1 s (:func:`~indoorloc.evaluation.rpe`); and, for the run named "EKF", the NEES
    at every row (``ekf_nees``, with its times) and the NIS of its updates (``ekf_nis``).
    """
    from ..evaluation import associate, evaluate, nees, rpe
    from ..fusion.base import localize, make

    gt = log.ground_truth
    out = {"estimates": {}, "scores": {}}
    for name, (method, streams) in (runs or PLANE_RUNS).items():
        est = make(method, log)
        track = localize(log, est, streams=streams)
        a = associate(gt, track)
        out["estimates"][name] = track
        out["scores"][name] = {**evaluate(gt, track), "rpe": rpe(a, 1.0)}
        if name == "EKF":
            ok = np.isfinite(a.cov).all(axis=(1, 2))
            out["ekf_nees"] = {"t_s": a.t_s[ok], "nees": nees(a)}
            out["ekf_nis"] = est.nis_frame()
    return out
