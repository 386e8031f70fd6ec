"""Simulated seconds per wall-clock second of both engines, all sensors fitted.

Both engines drive the same open-loop commands (a 1 m circle round the middle of the
thesis's lab, over the crack and the carpet, with a stop every 20 s) with encoders,
gyro, Northstar and sonar on, and build the log at the end; the timed span includes
the sensor models and the log. PyBullet steps at 240 Hz. A third figure times the
kinematic twin in closed loop (the truth-driven follower of experiment 1, one
controller call per 100 ms), where Python's per-period overhead is what counts.
Each figure is the best of a few repeats. The machine is shared, so each open-loop
figure comes twice: per wall-clock second (what was asked for) and per CPU second of
this process (``*_cpu``: what the wall figure would be with a core to itself).
"""

from __future__ import annotations

import time

import numpy as np

from ..simulation import make_simulator
from ..simulation.scenarios import LAB_ROBOT_TRUE, run_scenario
from . import register_bench

CIRCLE_START = (1.5, 0.5, 0.0)
"""Start of the bench circle: centre (1.5, 1.5), radius 1 m, anticlockwise."""


def circle_commands(duration_s: float, rate_hz: float = 10.0):
    """Wheel-speed commands: 0.2 m/s on a 1 m circle, 2 s standstill every 20 s."""
    n = round(duration_s * rate_hz)
    t = np.arange(n) / rate_hz
    moving = (t % 20.0) < 18.0
    v, omega = 0.2 * moving, 0.2 * moving
    half = LAB_ROBOT_TRUE.wheelbase_m / 2.0  # the follower would use the nominal; no matter
    return v - omega * half, v + omega * half


def _open_loop_factor(engine: str, duration_s: float, repeats: int) -> tuple[float, float]:
    """Best (wall, CPU) real-time factors of an open-loop run with every sensor."""
    vl, vr = circle_commands(duration_s)
    wall, cpu = 0.0, 0.0
    for _ in range(repeats):
        tic, tic_cpu = time.perf_counter(), time.process_time()
        sim = make_simulator(engine, robot_true=LAB_ROBOT_TRUE, seed=0, start_pose=CIRCLE_START)
        with sim:
            sim.drive(vl, vr)
            sim.to_log()
        wall = max(wall, duration_s / (time.perf_counter() - tic))
        cpu = max(cpu, duration_s / (time.process_time() - tic_cpu))
    return wall, cpu


def _closed_loop_factor(repeats: int) -> float:
    best = 0.0
    for _ in range(repeats):
        tic = time.perf_counter()
        log = run_scenario("exp1-x", seed=0, engine="kinematic")
        best = max(best, float(log.ground_truth["t"].iloc[-1]) / (time.perf_counter() - tic))
    return best


@register_bench("simulation")
def simulation_rates(quick: bool = False) -> dict:
    repeats = 1 if quick else 3
    pyb, pyb_cpu = _open_loop_factor("pybullet", 10.0 if quick else 60.0, repeats)
    kin, kin_cpu = _open_loop_factor("kinematic", 120.0 if quick else 1200.0, repeats)
    return {
        "pybullet_realtime_factor": pyb,
        "kinematic_realtime_factor": kin,
        "pybullet_realtime_factor_cpu": pyb_cpu,
        "kinematic_realtime_factor_cpu": kin_cpu,
        "kinematic_closed_loop_realtime_factor": _closed_loop_factor(repeats),
    }
