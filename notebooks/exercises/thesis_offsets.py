"""Exercise ex-navigation-3 (chapter Driving to a goal): the thesis's offsets.

Fill in ``thesis_polar_errors`` and check it with

    indoorloc check thesis-offsets notebooks/exercises/thesis_offsets.py
"""


def thesis_polar_errors(pose, goal):
    """The controller's errors (Eq. 25) as the thesis's code computes them.

    Parameters
    ----------
    pose, goal : (float, float, float)
        x_m, y_m, theta_rad of the robot and of the goal, room frame.

    Returns
    -------
    (float, float, float)
        rho_m, gamma_rad, delta_rad as ``indoorloc.navigation.controller.polar_errors``
        defines them, but with the thesis's offsets (65 mm on the robot's x and y, 25 mm
        off the destination's y, added in the room frame), angles wrapped to [-pi, pi].
    """
    raise NotImplementedError
