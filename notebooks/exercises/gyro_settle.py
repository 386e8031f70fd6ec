"""Exercise ex-calibration-3 (chapter Calibrating odometry and the gyroscope): know when to
stop standing still.

Fill in ``settle`` and check it with

    indoorloc check gyro-settle notebooks/exercises/gyro_settle.py
"""


def settle(t_s, omega_rad_s, accuracy_rad_s, noise):
    """Stand still until the running mean of the gyro is a good enough bias estimate.

    Parameters
    ----------
    t_s : array, shape (N,)
        Sample times of a gyro at rest, evenly spaced by ``dt = t_s[1] - t_s[0]``.
    omega_rad_s : array, shape (N,)
        Its raw output, rad/s.
    accuracy_rad_s : float
        Wanted accuracy of the bias, rad/s, at three standard errors.
    noise : indoorloc.calibration.AllanNoise
        The gyro's Allan model; ``noise.adev(T)`` is the standard error of a mean over
        ``T`` seconds.

    Returns
    -------
    (float, float) or None
        At the first sample ``k`` whose record length ``T = (k + 1) dt`` satisfies
        ``3 noise.adev(T) <= accuracy_rad_s``: ``(t_s[k], mean of omega_rad_s[:k + 1])``.
        None when no sample of the record gets there.
    """
    raise NotImplementedError
