"""Exercise ex-simulated_lab-3 (chapter The simulated lab): slip for the twin.

Fill in ``slipping_ground_speed`` and check it with

    indoorloc check twin-slip notebooks/exercises/twin_slip.py
"""


def slipping_ground_speed(rim_speed_m_s, on_patch, mu, dt_s, g_m_s2=9.81):
    """How fast one wheel's contact point really moves over the floor, step by step.

    Parameters
    ----------
    rim_speed_m_s : array, shape (N,)
        The wheel's commanded rim speed in each step (what its encoder sees), m/s.
    on_patch : array of bool, shape (N,)
        Whether the wheel's contact point is on the slippery patch in that step.
    mu : float
        The patch's friction coefficient.
    dt_s : float
        Step length.
    g_m_s2 : float
        Gravity.

    Returns
    -------
    array, shape (N,)
        The ground speed in each step. Off the patch the wheel grips: ground speed =
        rim speed. On it, friction changes the ground speed by at most ``mu g dt`` per
        step towards the rim speed (speeding up and braking alike). Before the first
        step the ground speed equals the first rim speed.
    """
    raise NotImplementedError
