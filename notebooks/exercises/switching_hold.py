"""Exercise ex-gyrodometry-3 (chapter Kalman filtering and gyrodometry): a switching rule
with memory.

Fill in ``hold_switch`` and check it with

    indoorloc check switching-hold notebooks/exercises/switching_hold.py
"""


def hold_switch(odo_rate_rad_s, gyro_rate_rad_s, threshold_rad_s, hold_cycles):
    """The yaw rate Borenstein and Feng's rule uses in each cycle, with a hold.

    Parameters
    ----------
    odo_rate_rad_s : array, shape (N,)
        Odometry's yaw rate in each cycle, rad/s.
    gyro_rate_rad_s : array, shape (N,)
        The gyro's mean rate in each cycle, rad/s; NaN in a cycle without a gyro sample.
    threshold_rad_s : float
        A cycle *triggers* when it has a gyro sample and |gyro - odometry| exceeds this.
    hold_cycles : int
        After a trigger the gyro is also used in the next ``hold_cycles`` cycles (those
        without a gyro sample use odometry, but still count); a trigger during a hold
        starts it again. With 0 this is ``GyrodometrySwitching``'s rule.

    Returns
    -------
    array, shape (N,)
        The yaw rate used in each cycle, rad/s.
    """
    raise NotImplementedError
