"""Reference solution: the thesis's offsets in the controller (chapter Driving to a goal)."""

import math


def thesis_polar_errors(pose, goal):
    x, y, theta = pose[0] + 0.065, pose[1] + 0.065, pose[2]  # CurX + 65 mm, CurY + 65 mm
    xg, yg, theta_g = goal[0], goal[1] - 0.025, goal[2]  # DestY - 25 mm
    rho = math.hypot(xg - x, yg - y)
    bearing = math.atan2(yg - y, xg - x) if rho > 0.0 else theta_g
    return (
        rho,
        math.remainder(bearing - theta, 2 * math.pi),
        math.remainder(bearing - theta_g, 2 * math.pi),
    )
