"""Reference solution: method two's beacon update with the fix's own variances and a gate
(chapter Fusing Northstar: methods one and two)."""

import math

import numpy as np


def adaptive_update(pose, P, fix, mount_xyt, gate=9.21):
    pose = np.asarray(pose, dtype=float)
    P = np.asarray(P, dtype=float)
    mx, my, _ = mount_xyt
    c, s = math.cos(pose[2]), math.sin(pose[2])
    predicted = pose[:2] + np.array([c * mx - s * my, s * mx + c * my])
    H = np.array([[1.0, 0.0, -s * mx - c * my], [0.0, 1.0, c * mx - s * my]])
    R = np.diag([fix["var_x"], fix["var_y"]])
    S = H @ P @ H.T + R
    r = np.array([fix["x"], fix["y"]], dtype=float) - predicted
    if r @ np.linalg.solve(S, r) > gate:
        return pose.copy(), P.copy(), False
    K = np.linalg.solve(S, H @ P).T
    new = pose + K @ r
    new[2] = (new[2] + math.pi) % (2.0 * math.pi) - math.pi
    I_KH = np.eye(3) - K @ H
    P_new = I_KH @ P @ I_KH.T + K @ R @ K.T
    return new, 0.5 * (P_new + P_new.T), True
