"""Reference solution: a switching rule with memory (chapter Kalman filtering and gyrodometry)."""

import math

import numpy as np


def hold_switch(odo_rate_rad_s, gyro_rate_rad_s, threshold_rad_s, hold_cycles):
    odo = np.asarray(odo_rate_rad_s, dtype=float)
    gyro = np.asarray(gyro_rate_rad_s, dtype=float)
    out = odo.copy()
    left = 0  # cycles of the hold still to come
    for k in range(odo.size):
        have_gyro = not math.isnan(gyro[k])
        if have_gyro and abs(gyro[k] - odo[k]) > threshold_rad_s:
            out[k] = gyro[k]
            left = hold_cycles
        elif left > 0:
            left -= 1
            if have_gyro:
                out[k] = gyro[k]
    return out
