"""Northstar alone: the beacon's pose fixes, averaged over an N-point window.

Thesis Sec. 2.1.2.2 and 4.9.1 (Fig. 34): the thesis read the detector through
Northstar's "N-point average window" and took 20 samples at every test point. Here the
window runs online: the estimate is the mean of the last ``window_n`` fixes (a circular
mean for the heading). A moving robot makes the window lag by about half its length;
at the thesis's 0.1 m/s and 10 fixes/s a 20-point window trails by ~10 cm, and at the
thesis's 20 s stops it has long caught up. Before the first fix the estimate is the
start pose.

A fix is the pose of the *detector*; the base pose follows through the detector's
mounting pose from ``meta.toml [sensors.beacon.mount]`` (or ``sensors.northstar``).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from ..geometry import compose, inverse
from ..logs.sensors import sensor_mount
from .base import Estimator, register_method

__all__ = ["BEACON_SENSOR_NAMES", "THESIS_WINDOW_N", "Northstar"]

THESIS_WINDOW_N = 20
"""Points per average in the thesis's experiment 1 (Sec. 4.9.1)."""

BEACON_SENSOR_NAMES = ("beacon", "northstar")
"""Legacy names of the detector's sensor in ``meta.toml`` (any sensor with ``stream =
"beacon"`` works: :func:`indoorloc.logs.sensors.sensor_mount`)."""


@register_method("northstar")
class Northstar(Estimator):
    """Mean of the last ``window_n`` Northstar fixes (base frame); no covariance.

    Parameters
    ----------
    window_n : int
        Fixes per average (1: every raw fix).
    """

    requires_streams = (("beacon",),)

    def __init__(self, robot=None, meta=None, window_n: int = THESIS_WINDOW_N):
        super().__init__(robot, meta)
        if int(window_n) != window_n or window_n < 1:
            raise ValueError(f"window_n must be a positive integer, found {window_n!r}")
        self.window_n = int(window_n)
        self.unmount = inverse(sensor_mount(self.meta, "beacon"))
        self._pose = np.zeros(3)
        self._window: deque = deque(maxlen=self.window_n)

    @property
    def has_fix(self) -> bool:
        return bool(self._window)

    def start(self, t_s, pose0, cov0=None):
        self.t_s = float(t_s)
        self._pose = np.asarray(pose0, dtype=float).copy()
        self._window.clear()

    @property
    def pose(self):
        return self._pose.copy()

    def base_pose(self, data: dict) -> np.ndarray:
        """Base-frame pose of one fix: detector pose composed with the inverse mount."""
        return compose(np.array([data["x"], data["y"], data["theta"]], dtype=float), self.unmount)

    def on_beacon(self, t_s, data):
        self._window.append(self.base_pose(data))
        w = np.array(self._window)
        heading = math.atan2(np.sin(w[:, 2]).sum(), np.cos(w[:, 2]).sum())
        self._pose = np.array([w[:, 0].mean(), w[:, 1].mean(), heading])
        return True
