"""Reference solution: when to stop standing still (chapter Calibrating odometry and the gyro)."""

import numpy as np


def settle(t_s, omega_rad_s, accuracy_rad_s, noise):
    t = np.asarray(t_s, dtype=float)
    w = np.asarray(omega_rad_s, dtype=float)
    dt = t[1] - t[0]
    length = dt * np.arange(1, t.size + 1)
    ok = np.flatnonzero(3.0 * noise.adev(length) <= accuracy_rad_s)
    if ok.size == 0:
        return None
    k = int(ok[0])
    return float(t[k]), float(w[: k + 1].mean())
