"""Reference solution: the Jacobians of the EKF's motion model (chapter Filtering: from
Bayes to particles)."""

import math

import numpy as np


def motion_jacobians(x, dt_s, travel_m, gyro_rad_s):
    dth = (gyro_rad_s - x[3]) * dt_s
    m = x[2] + 0.5 * dth  # the mid-point heading
    dx, dy = travel_m * math.cos(m), travel_m * math.sin(m)
    g = np.array([-0.5 * dy, 0.5 * dx, 1.0, 0.0])  # d(new state) / d(dth)
    F = np.eye(4)
    F[0, 2], F[1, 2] = -dy, dx
    F[:, 3] += g * -dt_s  # the bias enters through dth = (w - b) dt
    return F, g
