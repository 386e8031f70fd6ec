"""Offline: a Rauch-Tung-Striebel smoother on the filterpy-based EKFs.

The thesis's robot localises online, and every registered method here is online. A log
replayed after the run can do better: each pose is estimated from the whole log, the
sightings after it as well as before. That matters where absolute fixes pause (a
TurtleBot that sees no marker for a minute): the online filter drifts through the gap,
the smoother closes it from both ends. Rauch, Tung & Striebel 1965; the recursion as in
Bar-Shalom et al. 2001, Sec. 8.6, with the heading wrapped in every difference.

filterpy's ``rts_smoother`` takes one linear model for every step; here each step has
its own Jacobian ``F`` and noise ``Q``, recorded as the filter runs.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..logs import Log
from .base import COV_COLUMNS, localize, make
from .ekf import _wrap  # a float's wrap: geometry.wrap_angle's numpy round trip costs more

__all__ = ["smooth"]


def smooth(log: Log, method: str = "ekf_scale", **kwargs) -> pd.DataFrame:
    """Fixed-interval smoothed poses of ``log`` from ``method`` (an EKF on filterpy's
    state vector: ``dense``, as every EKF with state blocks is).

    Returns an estimate table (t, x, y, theta, covariance) with one row per prediction
    step of the filter, like :func:`~indoorloc.fusion.localize`'s.
    """
    est = make(method, log, **kwargs)
    if not getattr(est, "dense", False):
        raise ValueError(f"smooth needs a filterpy-based EKF, not {method!r}")
    steps: list[tuple] = []
    predict = est._predict

    def recording(dt, dP, w, gyro, q_th):
        # the state before the step (the posterior of the previous instant) and after it
        x0, P0 = est.kf.x.copy(), est.kf.P.copy()
        predict(dt, dP, w, gyro, q_th)
        steps.append((est._t_pred, x0, P0, est.kf.F.copy(), est.kf.x.copy(), est.kf.P.copy()))

    est._predict = recording
    localize(log, est)
    if not steps:
        raise ValueError("the filter made no prediction step: nothing to smooth")
    n = len(steps)
    # posterior at step j's end time: the state before step j + 1 (last: the final state)
    post_x = [s[1] for s in steps[1:]] + [est.kf.x.copy()]
    post_P = [s[2] for s in steps[1:]] + [est.kf.P.copy()]
    xs, Ps = post_x[-1].copy(), post_P[-1].copy()
    out = np.empty((n, 4 + len(COV_COLUMNS)))
    for j in range(n - 1, -1, -1):
        if j < n - 1:
            _, _, _, F, x_prior, P_prior = steps[j + 1]
            C = np.linalg.solve(P_prior, F @ post_P[j]).T
            d = xs - x_prior
            d[2] = _wrap(float(d[2]))
            xs = post_x[j] + C @ d
            xs[2] = _wrap(float(xs[2]))
            Ps = post_P[j] + C @ (Ps - P_prior) @ C.T
            Ps = 0.5 * (Ps + Ps.T)
        out[j] = (steps[j][0], *xs[:3], Ps[0, 0], Ps[0, 1], Ps[0, 2], Ps[1, 1], Ps[1, 2], Ps[2, 2])
    frame = pd.DataFrame(out, columns=["t", "x", "y", "theta", *COV_COLUMNS])
    return frame.drop_duplicates("t", keep="last").reset_index(drop=True)
