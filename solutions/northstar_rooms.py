"""Reference solution: Northstar fixes of several rooms in one world frame (chapter Sensors)."""

import numpy as np

from indoorloc.geometry import compose


def fixes_to_world(fixes, projectors):
    frames = {p.room_id: p.pose_xyt for p in projectors}
    room_pose = np.array([frames[int(r)] for r in fixes["room"]], dtype=float)
    local = np.column_stack([fixes["x"], fixes["y"], fixes["theta"]]).astype(float)
    return compose(room_pose, local).reshape(-1, 3)
