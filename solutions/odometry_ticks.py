"""Reference solution: odometry from cumulative 16-bit encoder counts (chapter Odometry)."""

import numpy as np


def my_odometry(ticks_left, ticks_right, params):
    half = 32768
    d_left = (np.diff(np.asarray(ticks_left, dtype=np.int64)) + half) % (2 * half) - half
    d_right = (np.diff(np.asarray(ticks_right, dtype=np.int64)) + half) % (2 * half) - half
    du_l = d_left * params.metres_per_tick_left
    du_r = d_right * params.metres_per_tick_right
    dp = (du_r + du_l) / 2.0
    dth = (du_r - du_l) / params.wheelbase_m
    theta = np.concatenate([[0.0], np.cumsum(dth)])
    mid = theta[:-1] + dth / 2.0
    chord = dp * np.sinc(dth / (2.0 * np.pi))
    x = np.concatenate([[0.0], np.cumsum(chord * np.cos(mid))])
    y = np.concatenate([[0.0], np.cumsum(chord * np.sin(mid))])
    theta = (theta + np.pi) % (2.0 * np.pi) - np.pi
    return np.column_stack([x, y, theta])
