"""Reference solution: a landmark with an unknown offset (chapter A consistent filter, and
the kidnapped robot)."""

import math

import numpy as np


def offset_landmark_model(x, mount, landmark_xy, offset_xy):
    mx, my, mt = mount
    c, s = math.cos(x[2]), math.sin(x[2])
    a, b = -(s * mx + c * my), c * mx - s * my  # d(sensor position) / d(theta)
    dx = landmark_xy[0] + offset_xy[0] - (x[0] + c * mx - s * my)
    dy = landmark_xy[1] + offset_xy[1] - (x[1] + s * mx + c * my)
    q = dx * dx + dy * dy
    r = math.sqrt(q)
    bearing = math.atan2(dy, dx) - x[2] - mt
    bearing = (bearing + math.pi) % (2.0 * math.pi) - math.pi
    dr = np.array([dx / r, dy / r])  # d r / d landmark position
    db = np.array([-dy / q, dx / q])  # d bearing / d landmark position
    H = np.array(
        [
            [-dr[0], -dr[1], -(dx * a + dy * b) / r, 0.0, dr[0], dr[1]],
            [-db[0], -db[1], (dy * a - dx * b) / q - 1.0, 0.0, db[0], db[1]],
        ]
    )
    return (r, bearing), H
