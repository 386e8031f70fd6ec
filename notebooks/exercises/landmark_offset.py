"""Exercise ex-consistent_filter-3 (chapter A consistent filter, and the kidnapped robot):
a landmark with an unknown offset.

Fill in ``offset_landmark_model`` and check it with

    indoorloc check landmark-offset notebooks/exercises/landmark_offset.py
"""


def offset_landmark_model(x, mount, landmark_xy, offset_xy):
    """Range and bearing to a landmark whose true place is its mapped place plus an offset.

    Parameters
    ----------
    x : array, shape (6,)
        The filter's state: x_m, y_m, theta_rad, gyro bias (rad/s), then the landmark's
        offset dx_m, dy_m (the two new states).
    mount : (float, float, float)
        The sensor's pose on the robot (x_m, y_m, yaw_rad).
    landmark_xy : (float, float)
        The landmark's position in the map (``landmarks.csv``).
    offset_xy : (float, float)
        The offset states' current values (``x[4:6]``).

    Returns
    -------
    ((float, float), array (2, 6))
        The predicted range (m) and bearing (rad, wrapped to [-pi, pi)) from the mounted
        sensor to ``landmark_xy + offset_xy``, and their Jacobian with respect to the six
        states (``indoorloc.fusion.ekf.landmark_model`` gives the first four columns).
    """
    raise NotImplementedError
