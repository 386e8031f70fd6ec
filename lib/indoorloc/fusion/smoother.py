"""Offline: a Rauch-Tung-Striebel smoother on the EKF.

The thesis's robot localises online, and every registered method here is online. A log
replayed after the run can do better: each pose is estimated from the whole log, the
sightings after it as well as before. That matters where absolute fixes pause (a
TurtleBot that sees no marker for a minute): the online filter drifts through the gap,
the smoother closes it from both ends. Rauch, Tung & Striebel 1965; the recursion as in
Bar-Shalom et al. 2001, Sec. 8.6, with the heading wrapped in every difference.

filterpy's ``rts_smoother`` takes one linear model for every step; here each step has
its own Jacobian ``F`` and noise ``Q``, recorded as the filter runs
(:attr:`~indoorloc.fusion.ekf.EKF.recorded`), and the recursion is a compiled kernel
(:func:`~indoorloc.fusion.ekf.kernels.rts_backward`).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..logs import Log
from .base import COV_COLUMNS, localize, make
from .ekf import kernels

__all__ = ["smooth", "smooth_recorded"]


def smooth(log: Log, method: str = "ekf_scale", **kwargs) -> pd.DataFrame:
    """Fixed-interval smoothed poses of ``log`` from ``method`` (an EKF: a filter whose
    state is one vector and covariance, ``dense``, as every EKF's is).

    Returns an estimate table (t, x, y, theta, covariance) with one row per prediction
    step of the filter, like :func:`~indoorloc.fusion.localize`'s.
    """
    est = make(method, log, **kwargs)
    if not getattr(est, "dense", False):
        raise ValueError(f"smooth needs an EKF, not {method!r}")
    est.recorded = []  # every prediction step: its end time, x and P before and after, F
    localize(log, est)
    return smooth_recorded(est)


def smooth_recorded(est) -> pd.DataFrame:
    """The smoothed track of a filter ``est`` that has run over a log with
    ``est.recorded`` set to a list (as :func:`smooth` runs it): for a caller that wants
    the online estimate of the same run too, without running the filter twice."""
    if not est.recorded:
        raise ValueError("the filter made no prediction step: nothing to smooth")
    t, x, P, F = (np.concatenate([np.asarray(c[k]) for c in est.recorded]) for k in range(4))
    # posterior at step j's end time: the state before step j + 1 (last: the final state)
    post_x = np.concatenate([x[1:, 0], est.kf.x[None]])
    post_P = np.concatenate([P[1:, 0], est.kf.P[None]])
    prior_x, prior_P = np.ascontiguousarray(x[:, 1]), np.ascontiguousarray(P[:, 1])
    out = np.empty((len(t), len(COV_COLUMNS) + 3))
    kernels.rts_backward(post_x, post_P, F, prior_x, prior_P, out)
    frame = pd.DataFrame(np.column_stack([t, out]), columns=["t", "x", "y", "theta", *COV_COLUMNS])
    return frame.drop_duplicates("t", keep="last").reset_index(drop=True)
