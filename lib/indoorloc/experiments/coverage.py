"""Beyond the thesis: several Northstar projectors, and how far apart they may stand.

The thesis used one projector and found it good within about 2 m (Sec. 4.7); it
concludes that fusing Northstar with gyrodometry makes the system need fewer beacons.
More projectors widen the covered floor (each is a room of its own; the detector hands
off between rooms, and a surveyed rotation + translation maps every room frame into the
world, thesis Sec. 2.1.2.2). How far apart may they stand for a given error budget?

The study drives the robot down a corridor past a row of projectors ``spacing_m``
apart, :data:`LATERAL_OFFSET_M` to one side of the line beneath them, in the kinematic
twin with the physical Northstar model of :mod:`indoorloc.sensors.northstar`. Each
beacon fix is mapped from its room's frame into the world by the projector's surveyed
pose (:func:`fixes_in_world`), and two localizers are scored over the same drive:

The survey is the installer's (:func:`survey_rooms`): a tilted projector shifts its
whole room frame by centimetres, so before use the detector is read at a ruled mark
under each projector (20 frames, the N-point window) and the room's offset from the
ruler is stored, as the thesis fixed its own origin where Northstar read zero.

- **Northstar alone**: at each instant, the error of the newest fix (its detector's
  pose against the truth), infinite when the newest fix is older than
  :data:`FIX_FRESH_S` (no coverage);
- **the EKF** (:mod:`indoorloc.fusion.ekf`), calibrated the thesis's way, fusing the
  same fixes with wheels and gyro, which carries it across the gaps.

For each spacing the score is the 95th percentile of the position error along the
corridor; :func:`largest_spacing` reads off the widest spacing that keeps it within a
budget.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pandas as pd

from ..evaluation import associate
from ..geometry import compose
from . import register
from .fusion_thesis import calibrated, thesis_calibration
from .montecarlo import run_trials, trial_seeds

__all__ = [
    "BUDGET_M",
    "SPACINGS_M",
    "corridor_world",
    "fixes_in_world",
    "largest_spacing",
    "plot_spacing_study",
    "spacing_study",
    "spacing_trial",
    "survey_rooms",
]

SPACINGS_M = (2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0)
"""Projector spacings tried: from discs that overlap to gaps of several metres."""
N_PROJECTORS = 3
"""Projectors in the row: the robot drives from under the first to under the last."""
LATERAL_OFFSET_M = 0.5
"""The corridor's centre line runs this far to the side of the projectors' row."""
SPEED_M_S = 0.2
"""Cruise speed in the corridor (faster than the thesis's 0.1 m/s: no stops to make)."""
FIX_FRESH_S = 0.5
"""A fix older than this (five frames at 10 Hz) no longer counts as coverage."""
BUDGET_M = 0.10
"""Error budget of the figure: 10 cm, twice Northstar's 5 cm in its optimum field."""
SETTLE_S = 5.0
"""Standstill at the start: the gyro's bias for the thesis's calibration (Sec. 4.3)."""


def corridor_world(spacing_m: float, n_projectors: int = N_PROJECTORS):
    """A flat floor with ``n_projectors`` along the x axis, ``spacing_m`` apart, rooms 0..n-1."""
    from ..simulation.world import LabWorld, ProjectorSpec

    if not spacing_m > 0:
        raise ValueError(f"spacing_m must be positive, got {spacing_m!r}")
    if not 1 <= n_projectors <= 10:
        raise ValueError(f"Northstar has 10 room IDs: 1 to 10 projectors, got {n_projectors}")
    length = spacing_m * (n_projectors - 1)
    return LabWorld(
        floor_min_m=(-2.0, -2.0),
        floor_size_m=(length + 4.0, 4.0),
        walls=False,
        projectors=tuple(ProjectorSpec(k * spacing_m, 0.0, 0.0, k) for k in range(n_projectors)),
    )


SURVEY_FRAMES = 20
"""Frames averaged at each survey mark (the thesis's N-point window)."""


def survey_rooms(world, seed: int) -> dict[int, tuple[float, float, float]]:
    """Each room's offset: the mean fix at a ruled mark under its projector, minus the mark.

    A survey session with the same installation as a run of ``seed`` (the simulator's
    sensor models are built from the same seed), the detector held at each projector's
    nominal origin facing its +x for :data:`SURVEY_FRAMES` frames. Returns room id ->
    (dx_m, dy_m, dtheta_rad) in that room's frame.
    """
    from ..robot import PIONEER_3DX
    from ..simulation.sensors_rig import RigConfig, build_sensor_models

    rig = RigConfig(sonar=False)
    ns = build_sensor_models(rig, PIONEER_3DX, world, np.random.SeedSequence(seed)).northstar
    rate = ns.params.rate_hz
    out = {}
    for k, p in enumerate(world.projectors):
        t = (k * (SURVEY_FRAMES + 5) + np.arange(SURVEY_FRAMES)) / rate
        mark = np.array([p.x_m, p.y_m, p.yaw_rad])
        fixes = ns.measure(t, np.tile(mark, (len(t), 1)))
        fixes = fixes[fixes["room"] == p.room]
        if not len(fixes):
            raise ValueError(f"survey: no fix of room {p.room} under its own projector")
        d = fixes[["x", "y"]].to_numpy(dtype=float).mean(axis=0)
        th = float(np.angle(np.exp(1j * fixes["theta"].to_numpy(dtype=float)).mean()))
        out[p.room] = (float(d[0]), float(d[1]), th)
    return out


def fixes_in_world(beacon: pd.DataFrame, world, offsets=None) -> pd.DataFrame:
    """Beacon fixes mapped from their room's frame into the world (surveyed poses).

    Each row's ``room`` picks the projector; the room's surveyed ``offsets`` (from
    :func:`survey_rooms`; None: none) are taken off and the projector's pose composes
    with the fix's pose. The ``var_*`` columns are rotated with x and y (exact for a
    projector yaw of 0 or pi).
    """
    rooms = {p.room: p for p in world.projectors}
    unknown = set(beacon["room"].astype(int)) - set(rooms)
    if unknown:
        raise ValueError(f"beacon: room id(s) {sorted(unknown)} have no projector in the world")
    room = beacon["room"].astype(int).to_numpy()
    proj = np.array([[rooms[r].x_m, rooms[r].y_m, rooms[r].yaw_rad] for r in room])
    local = beacon[["x", "y", "theta"]].to_numpy(dtype=float)
    if offsets:
        local = local - np.array([offsets.get(r, (0.0, 0.0, 0.0)) for r in room])
    pose = compose(proj, local)
    out = beacon.copy()
    out["x"], out["y"], out["theta"] = pose[:, 0], pose[:, 1], pose[:, 2]
    if {"var_x", "var_y"} <= set(out.columns):
        c2, s2 = np.cos(proj[:, 2]) ** 2, np.sin(proj[:, 2]) ** 2
        vx, vy = beacon["var_x"].to_numpy(), beacon["var_y"].to_numpy()
        out["var_x"], out["var_y"] = c2 * vx + s2 * vy, s2 * vx + c2 * vy
    return out


def _drive(spacing_m: float, seed: int):
    """The corridor run: a calibrated log whose beacon fixes are in the world frame."""
    from ..logs import Log
    from ..simulation.scenarios import LAB_ROBOT_TRUE, Scenario, Waypoint, run_scenario
    from ..simulation.sensors_rig import RigConfig

    world = corridor_world(spacing_m)
    length = spacing_m * (N_PROJECTORS - 1)
    sc = Scenario(
        name="corridor",
        description=f"past {N_PROJECTORS} projectors {spacing_m:g} m apart",
        start_pose=(0.0, LATERAL_OFFSET_M, 0.0),
        waypoints=(Waypoint(length, LATERAL_OFFSET_M),),
        speed_m_s=SPEED_M_S,
        world=lambda: world,
        initial_dwell_s=SETTLE_S,
        source="this book",
    )
    log = run_scenario(sc, seed=seed, robot_true=LAB_ROBOT_TRUE, rig=RigConfig(sonar=False))
    fixes = fixes_in_world(log.beacon, world, survey_rooms(world, seed))
    streams = {**log.streams, "beacon": fixes}
    log = Log(dict(log.meta), streams, log.path)
    return calibrated(log, thesis_calibration(log, seed)), world


def spacing_trial(seed: int, spacing_m: float) -> dict:
    """One corridor drive: per 10 Hz instant while moving, Northstar's and the EKF's error."""
    from ..fusion import localize
    from ..fusion.base import sensor_mount

    log, _ = _drive(spacing_m, seed)
    gt = log.ground_truth
    tg = gt["t"].to_numpy(dtype=float)
    moving_from = tg[0] + SETTLE_S
    t = np.arange(math.ceil(moving_from * 10) / 10, tg[-1], 0.1)
    truth = np.column_stack([np.interp(t, tg, gt[c].to_numpy(dtype=float)) for c in "xy"])
    # Northstar alone: newest fix at each instant, against the detector's true position
    b = log.beacon
    tb = b["t"].to_numpy(dtype=float)
    k = np.searchsorted(tb, t + 1e-9, side="right") - 1
    fresh = (k >= 0) & (t - tb[np.clip(k, 0, None)] <= FIX_FRESH_S)
    mount = sensor_mount(log.meta, "northstar", "beacon")
    theta = np.interp(t, tg, np.unwrap(gt["theta"].to_numpy(dtype=float)))
    det = compose(np.column_stack([truth, theta]), mount)[:, :2]
    fix = b[["x", "y"]].to_numpy(dtype=float)[np.clip(k, 0, None)]
    ns_err = np.where(fresh, np.hypot(*(fix - det).T), np.inf)
    # the EKF on the same log, sampled at the same instants
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a rejected fix says so
        est = localize(log, "ekf")
    a = associate(gt, est)
    j = np.clip(np.searchsorted(a.t_s, t + 1e-9, side="right") - 1, 0, None)
    ekf_err = a.position_error_m[j]
    return {
        "spacing_m": float(spacing_m),
        "x_m": truth[:, 0].tolist(),
        "northstar_error_m": [float(v) if math.isfinite(v) else None for v in ns_err],
        "ekf_error_m": ekf_err.tolist(),
    }


def _p95(values) -> float:
    """Nearest-rank 95th percentile; None (no fix) counts as infinite error."""
    v = np.sort(np.array([np.inf if x is None else x for x in values], dtype=float))
    return float(v[max(0, math.ceil(0.95 * v.size) - 1)])


def spacing_study(seed: int = 0, seeds: int = 3, spacings_m=SPACINGS_M) -> pd.DataFrame:
    """Per spacing: coverage share, and the 95th-percentile error of Northstar and the EKF.

    One row per spacing: ``coverage`` (share of instants with a fresh fix within
    :data:`BUDGET_M`), and per localizer the mean over seeds of each run's 95th
    percentile error (m; infinite when more than 5 % of the corridor has no fresh fix).
    """
    configs = [
        {"seed": s, "spacing_m": float(d)} for d in spacings_m for s in trial_seeds(seed, seeds)
    ]
    runs = run_trials(spacing_trial, configs, desc="coverage")
    rows = []
    for d in spacings_m:
        mine = [r for r in runs if r["spacing_m"] == float(d)]
        ns = [np.array([np.inf if v is None else v for v in r["northstar_error_m"]]) for r in mine]
        rows.append(
            {
                "spacing_m": float(d),
                "coverage": float(np.mean([np.mean(e <= BUDGET_M) for e in ns])),
                "northstar_p95_m": float(np.mean([_p95(r["northstar_error_m"]) for r in mine])),
                "ekf_p95_m": float(np.mean([_p95(r["ekf_error_m"]) for r in mine])),
            }
        )
    return pd.DataFrame(rows)


def largest_spacing(study: pd.DataFrame, budget_m: float = BUDGET_M) -> dict:
    """Widest spacing (m) whose 95th-percentile error stays within ``budget_m``, per localizer.

    None when no spacing tried meets the budget. Spacings are read in increasing order
    and the first failure ends the search (a wider spacing that passes by luck does not
    count).
    """
    out = {}
    for name, col in (("northstar", "northstar_p95_m"), ("ekf", "ekf_p95_m")):
        best = None
        for d, v in zip(study["spacing_m"], study[col], strict=True):
            if v > budget_m:
                break
            best = float(d)
        out[name] = best
    return out


def plot_spacing_study(study: pd.DataFrame, budget_m: float = BUDGET_M):
    """Two panels: coverage share, and 95th-percentile error against projector spacing."""
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4))
    ax.plot(study["spacing_m"], 100 * study["coverage"], "o-")
    ax.set(xlabel="projector spacing (m)", ylabel="corridor covered (%)",
           title=f"Northstar fixes within {100 * budget_m:.0f} cm", ylim=(0, 105))  # fmt: skip
    cap = 10 * budget_m  # draw "no coverage" at the top of the panel
    for col, name in (("northstar_p95_m", "Northstar alone"), ("ekf_p95_m", "EKF (fusion)")):
        v = np.minimum(study[col].to_numpy(), cap)
        bx.plot(study["spacing_m"], 100 * v, "o-", label=name)
    bx.axhline(100 * budget_m, color="0.4", ls="--", lw=1, label="budget")
    bx.set(xlabel="projector spacing (m)", ylabel="95th percentile error (cm)", yscale="log",
           title=f"error along the corridor (capped at {100 * cap:.0f} cm = no fix)")  # fmt: skip
    bx.legend(fontsize=8)
    fig.tight_layout()
    return fig


@register("coverage", "projector spacing for an error budget: Northstar alone vs the EKF")
def coverage(seed: int = 0, seeds: int = 1, quick: bool = False) -> dict:
    spacings = (2.0, 6.0) if quick else SPACINGS_M
    study = spacing_study(seed, seeds, spacings)
    out = {
        "budget_m": BUDGET_M,
        "largest_spacing_m": largest_spacing(study),
        "study": study.replace([np.inf], np.nan).to_dict(orient="list"),
    }
    from ..evaluation import json_safe

    return json_safe(out)
