"""Navigation: driving the robot on its pose estimate (thesis Sec. 4.8, 3.3 and 5).

``controller``
    The go-to-pose law of Aicardi et al. (1995) that the thesis's Eq. 25-26 print,
    with the P3-DX's speed and acceleration limits (:class:`GoToPose`).
``lyapunov``
    Its Lyapunov function and rate, for checking trajectories.
``unicycle``
    Closed loops on an ideal unicycle: continuous (solve_ivp) and sampled.
``mission``
    Waypoints with a dwell (the thesis's 25 cm / 20 s), the runner, and the loops on an
    ideal robot (:func:`run_ideal`) and in the simulated lab through an estimator
    (:func:`run_mission`).
``safe_mode``
    The GUI's safe mode on the front sonars (stop, back off, turn away).
``obstacles``, ``planner``
    Known obstacles; A* on an inflated occupancy grid, shortcutting (future work, Sec. 5).
``wander``
    Manual drive, auto-wander, a recorded drive session and an ipywidgets panel.
"""

from .controller import ControllerParams, GoToPose
from .mission import Mission, Waypoint, run_ideal, run_mission
from .planner import PlannerParams, plan_path
from .safe_mode import SafeMode, SafeModeParams

__all__ = [
    "ControllerParams",
    "GoToPose",
    "Mission",
    "PlannerParams",
    "SafeMode",
    "SafeModeParams",
    "Waypoint",
    "plan_path",
    "run_ideal",
    "run_mission",
]
