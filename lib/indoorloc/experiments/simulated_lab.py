"""The simulated lab chapter (thesis Sec. 3): the engines agree, the floor defects bite.

What the chapter "The simulated lab" shows and ``indoorloc run simulated-lab`` prints:

* the kinematic twin against PyBullet on a flat floor (same commands, same unequal
  wheels): the largest position and heading difference;
* what each of the thesis's non-systematic error sources (Sec. 2.1.2.1) does to nominal
  odometry in the physics engine, against the same drive on a perfect floor;
* a first look at uncalibrated odometry on experiment 2 (Eq. 27), in the twin.
"""

from __future__ import annotations

import math

import numpy as np

from ..estimators.odometry import odometry_from_ticks
from ..geometry import angle_diff
from ..robot import PIONEER_3DX
from ..simulation import RigConfig, make_simulator, thesis_lab
from ..simulation.scenarios import LAB_ROBOT_TRUE, get_scenario, run_scenario
from ..simulation.world import LabWorld
from . import register

ENCODERS_ONLY = RigConfig(gyro=False, northstar=False, sonar=False)


def agreement_commands():
    """7 s of commands: straight at 0.3 m/s, an on-the-spot turn, an arc, a stop."""
    vl = np.r_[np.full(20, 0.3), np.full(15, -0.1), np.full(25, 0.15), np.full(10, 0.0)]
    vr = np.r_[np.full(20, 0.3), np.full(15, 0.1), np.full(25, 0.3), np.full(10, 0.0)]
    return vl, vr


def engine_agreement(start_pose=(0.5, 0.5, 0.3)) -> dict:
    """Both engines, flat floor, the lab's true robot: paths and their largest gap."""
    paths = {}
    for engine in ("kinematic", "pybullet"):
        sim = make_simulator(
            engine,
            world=thesis_lab().flat(),
            robot_true=LAB_ROBOT_TRUE,
            rig=ENCODERS_ONLY,
            start_pose=start_pose,
        )
        with sim:
            sim.drive(*agreement_commands())
            paths[engine] = sim.readings("ground_truth")[["t", "x", "y", "theta"]].to_numpy()
    k, p = paths["kinematic"], paths["pybullet"]
    return {
        "paths": paths,
        "max_position_diff_m": float(np.hypot(k[:, 1] - p[:, 1], k[:, 2] - p[:, 2]).max()),
        "max_heading_diff_deg": float(np.degrees(np.abs(angle_diff(k[:, 3], p[:, 3]))).max()),
        "path_length_m": float(np.hypot(*np.diff(k[:, 1:3], axis=0).T).sum()),
    }


DEFECT_DRIVES = {
    "cable cover under one wheel": ((0.6, 1.0, math.pi / 2), [(0.3, 0.3, 40), (0.0, 0.0, 10)]),
    "floor crack": ((1.5, 0.4, 0.0), [(0.3, 0.3, 40), (0.0, 0.0, 10)]),
    "slippery patch, stop and go": ((2.5, 1.05, math.pi / 2), [(0.2, 0.2, 10), (0.0, 0.0, 10)] * 2),
    "slippery patch, turn on the spot": ((2.5, 1.25, math.pi / 2), [(-0.1, 0.1, 30), (0, 0, 10)]),
    "carpet": ((0.0, 2.9, 0.0), [(0.3, 0.3, 40), (0.0, 0.0, 10)]),
}
"""Short PyBullet drives over each floor defect of :func:`~..simulation.world.thesis_lab`:
start pose and (v_left, v_right, control periods) segments."""


def odometry_error(world: LabWorld, start_pose, segments, robot=PIONEER_3DX) -> tuple[float, float]:
    """Nominal odometry minus truth at the end of a PyBullet drive: (metres, degrees)."""
    sim = make_simulator(
        "pybullet", world=world, robot_true=robot, rig=ENCODERS_ONLY, start_pose=start_pose
    )
    with sim:
        for vl, vr, n in segments:
            sim.step(vl, vr, n)
        w, gt = sim.readings("wheels"), sim.readings("ground_truth")
    truth = gt[["x", "y", "theta"]].to_numpy()
    odo = odometry_from_ticks(w.ticks_left, w.ticks_right, robot, pose0=truth[0])
    return (
        float(np.hypot(*(odo[-1, :2] - truth[-1, :2]))),
        float(math.degrees(angle_diff(odo[-1, 2], truth[-1, 2]))),
    )


def defect_table() -> dict:
    """Per defect: odometry's end error on the lab floor and on a perfect floor.

    The robot here is the nominal one (no systematic error), so what remains is the
    defect's own doing; the perfect floor shows the engine's floor of error.
    """
    lab = thesis_lab()
    out = {}
    for name, (start, segments) in DEFECT_DRIVES.items():
        d, th = odometry_error(lab, start, segments)
        d0, th0 = odometry_error(lab.flat(), start, segments)
        out[name] = {
            "position_error_m": d,
            "heading_error_deg": th,
            "flat_position_error_m": d0,
            "flat_heading_error_deg": th0,
        }
    return out


def exp2_odometry_error_pct(seed: int = 0, engine: str = "kinematic", robot_true=None) -> dict:
    """Uncalibrated odometry on experiment 2 by Eq. 27, at every stop.

    Error % = |truth - estimate| / distance travelled, evaluated where the robot stands
    (the thesis measured the truth at each stop with a ruler). ``robot_true`` defaults
    to the lab's robot, :data:`~..simulation.scenarios.LAB_ROBOT_TRUE`.
    """
    log = run_scenario("exp2", seed=seed, engine=engine, robot_true=robot_true)
    w, gt = log.wheels, log.ground_truth
    truth = gt[["x", "y", "theta"]].to_numpy()
    odo = odometry_from_ticks(w.ticks_left, w.ticks_right, log.robot, pose0=truth[0])
    t_stop = np.array(log.meta["source"]["arrivals_t_s"]) + 1.0  # at rest on the mark
    i_w = np.searchsorted(w.t.to_numpy(), t_stop)
    i_g = np.searchsorted(gt.t.to_numpy(), t_stop)
    travelled = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(truth[:, :2], axis=0).T))])
    err = np.hypot(*(odo[i_w, :2] - truth[i_g, :2]).T)
    pct = 100.0 * err / travelled[i_g]
    return {
        "duration_s": float(gt.t.iloc[-1]),
        "path_length_m": get_scenario("exp2").path_length_m,
        "error_pct": pct.tolist(),
        "min_pct": float(pct.min()),
        "max_pct": float(pct.max()),
        "thesis_pct": [5.5, 15.0],
    }


@register("simulated-lab", "PyBullet vs kinematic twin, floor defects, exp. 2 odometry (Sec. 3)")
def simulated_lab(seed: int = 0, seeds: int = 1, quick: bool = False) -> dict:
    agree = engine_agreement()
    out = {
        "agreement": {k: v for k, v in agree.items() if k != "paths"},
        "defects": defect_table(),
    }
    if not quick:
        exp2 = exp2_odometry_error_pct(seed)
        out["exp2_odometry"] = {k: v for k, v in exp2.items() if k != "error_pct"}
    return out
