"""Exercise ex-filtering-2 (chapter Filtering: from Bayes to particles): the Jacobians of
the EKF's motion model.

Fill in ``motion_jacobians`` and check it with

    indoorloc check motion-jacobian notebooks/exercises/motion_jacobian.py
"""


def motion_jacobians(x, dt_s, travel_m, gyro_rad_s):
    """The Jacobians of one prediction step of the EKF's mid-point motion model.

    The step: heading increment ``dth = (gyro_rad_s - b) dt_s``, mid-point heading
    ``m = theta + dth / 2``, then ``x + travel_m cos m``, ``y + travel_m sin m``,
    ``theta + dth`` and ``b`` unchanged.

    Parameters
    ----------
    x : array, shape (4,)
        The state before the step: x_m, y_m, theta_rad, gyro bias b (rad/s).
    dt_s : float
        Length of the step, s.
    travel_m : float
        The wheels' travel over the step (Delta P), m.
    gyro_rad_s : float
        The gyro's raw rate (bias not removed), rad/s.

    Returns
    -------
    F : array, shape (4, 4)
        d(new state) / d(state).
    g : array, shape (4,)
        d(new state) / d(dth): how noise in the heading increment enters the state.
    """
    raise NotImplementedError
