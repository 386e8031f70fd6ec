"""The simulated lab: the thesis's room and robot, in PyBullet and as a kinematic twin.

Two engines behind one interface (:class:`~.engine.LabSimulator`):

:class:`~.pybullet_lab.PyBulletLab`
    rigid-body physics at 240 Hz: the robot from a URDF generated from its parameters,
    wheels driven by velocity-controlled motors, a caster, and the thesis's floor
    defects (bumps, a crack, a slippery patch, carpet) as parts of the scene.
:class:`~.kinematic.KinematicLab`
    pure numpy, the same commands, sensors and log, no slip: fast enough for
    Monte Carlo runs.

Both take a :class:`~.world.LabWorld`, a true and a nominal
:class:`~indoorloc.robot.DiffDriveParams`, a :class:`~.sensors_rig.RigConfig` and a
seed; both step on wheel-speed commands (``step``, ``drive``, ``run(controller)``),
expose the truth (``pose``) and the sensor readings (``latest``, ``new_messages``),
and write a :class:`~indoorloc.logs.Log` (``to_log``). :mod:`.scenarios` holds the
thesis's runs.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .engine import LabSimulator

__all__ = [
    "ENGINES",
    "KinematicLab",
    "LabSimulator",
    "LabWorld",
    "Mount",
    "RigConfig",
    "SensorModels",
    "make_simulator",
    "thesis_lab",
    "umbmark_hall",
]

ENGINES = ("pybullet", "kinematic")

_LAZY = {
    "LabSimulator": "engine",
    "KinematicLab": "kinematic",
    "Mount": "sensors_rig",
    "RigConfig": "sensors_rig",
    "SensorModels": "sensors_rig",
    "LabWorld": "world",
    "thesis_lab": "world",
    "umbmark_hall": "world",
}
"""Names loaded from their modules on first use (PEP 562), so that ``indoorloc --help``
can list :data:`ENGINES` without importing the simulator (numpy, pandas)."""


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def make_simulator(engine: str = "kinematic", **kwargs) -> LabSimulator:
    """A simulator by engine name; keyword arguments as for :class:`LabSimulator`."""
    if engine == "kinematic":
        from .kinematic import KinematicLab

        return KinematicLab(**kwargs)
    if engine == "pybullet":
        from .pybullet_lab import PyBulletLab  # imports pybullet only when asked for

        return PyBulletLab(**kwargs)
    raise ValueError(f"engine must be one of {', '.join(ENGINES)}, not {engine!r}")
