"""Exercise ex-sensors-3 (chapter Sensors): Northstar fixes of several rooms in one world
frame.

Fill in ``fixes_to_world`` and check it with

    indoorloc check northstar-rooms notebooks/exercises/northstar_rooms.py
"""


def fixes_to_world(fixes, projectors):
    """Detector poses in the world frame from fixes given in their rooms' frames.

    Parameters
    ----------
    fixes : pandas.DataFrame
        As ``indoorloc.sensors.northstar.Northstar.measure`` returns them: columns ``x``,
        ``y`` (m) and ``theta`` (rad) in the frame of the projector whose room ID is in
        column ``room``.
    projectors : list of indoorloc.sensors.northstar.Projector
        Each with its ``room_id`` and the pose ``pose_xyt`` of its room frame in the world.

    Returns
    -------
    array, shape (N, 3)
        x_m, y_m, theta_rad of each fix in the world frame, theta wrapped to [-pi, pi).
    """
    raise NotImplementedError
