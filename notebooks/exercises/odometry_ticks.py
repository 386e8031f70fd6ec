"""Exercise ex-odometry-3 (chapter Odometry): odometry from encoder counts.

Fill in ``my_odometry`` and check it with

    indoorloc check odometry-ticks notebooks/exercises/odometry_ticks.py
"""


def my_odometry(ticks_left, ticks_right, params):
    """Poses from cumulative encoder counts.

    Parameters
    ----------
    ticks_left, ticks_right : array of int, shape (N,)
        Cumulative counts as the robot reports them: 16-bit, so they wrap at 65536.
    params : indoorloc.robot.DiffDriveParams
        ``params.metres_per_tick_left``, ``params.metres_per_tick_right`` (Eq. 1) and
        ``params.wheelbase_m`` (Eq. 2).

    Returns
    -------
    array, shape (N, 3)
        x_m, y_m, theta_rad after each sample, starting from (0, 0, 0); the exact arc
        for each step (exercise ex-odometry-1); theta wrapped to [-pi, pi).
    """
    raise NotImplementedError
