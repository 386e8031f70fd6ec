"""Reference solution: slip for the kinematic twin (chapter The simulated lab)."""

import numpy as np


def slipping_ground_speed(rim_speed_m_s, on_patch, mu, dt_s, g_m_s2=9.81):
    cmd = np.asarray(rim_speed_m_s, dtype=float)
    patch = np.asarray(on_patch, dtype=bool)
    dv_max = mu * g_m_s2 * dt_s  # what friction can change the ground speed by in a step
    out = np.empty_like(cmd)
    v = cmd[0]
    for k in range(cmd.size):
        v = v + np.clip(cmd[k] - v, -dv_max, dv_max) if patch[k] else cmd[k]
        out[k] = v
    return out
