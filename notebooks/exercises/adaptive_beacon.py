"""Exercise ex-northstar-fusion-3 (chapter Fusing Northstar: methods one and two): let the
beacon's noise follow the distance.

Fill in ``adaptive_update`` and check it with

    indoorloc check adaptive-beacon notebooks/exercises/adaptive_beacon.py
"""


def adaptive_update(pose, P, fix, mount_xyt, gate=9.21):
    """Method two's beacon update with the fix's own variances, behind a chi-square gate.

    Parameters
    ----------
    pose : array, shape (3,)
        The filter's x_m, y_m, theta_rad before the fix.
    P : array, shape (3, 3)
        Its covariance.
    fix : dict
        ``x``, ``y``: the detector's position (m); ``var_x``, ``var_y``: the variances the
        detector reports with it (m^2), used as the diagonal of R.
    mount_xyt : (float, float, float)
        The detector's pose in the robot's frame (only x and y matter: the lever arm).
    gate : float
        Reject the fix when the squared Mahalanobis distance of its residual,
        r^T S^-1 r with S = H P H^T + R, exceeds this (9.21: chi-square, 2 dof, 99 %).

    Returns
    -------
    (array (3,), array (3, 3), bool)
        The updated pose (theta wrapped to [-pi, pi)), its covariance (Joseph form) and
        whether the fix was used; a rejected fix returns the pose and P unchanged.
    """
    raise NotImplementedError
