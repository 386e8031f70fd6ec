"""The lab in PyBullet: the robot from its generated URDF, the floor and its defects.

Every item of :class:`~.world.LabWorld` becomes a body: the floor plane with its 0.5 m
grid (thesis Fig. 32, drawn as visual-only strips), the walls and obstacles as boxes,
bumps and cracks as low ridges the wheels must climb, the slippery patch and the carpet
as thin slabs with their own friction and (carpet) contact softness. The ceiling is
not a body: the Northstar model computes its spots from the projector specs, and a
ceiling would hide the scene from the render camera. The projector hangs as a small
visual box.

PyBullet runs headless (``p.DIRECT``) at 240 Hz; each wheel is a velocity-controlled
motor with a torque limit, so the tyres can break loose where the floor lets them.
PyBullet prints to the C-level stdout (its build banner on import, warnings on load);
:func:`quiet` keeps that chatter out of notebooks and terminals.

Friction in Bullet is the product of the two bodies' coefficients: the tyres are 1.0
so a floor item's coefficient is the contact's; the caster is 0 (it only carries load).
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from .engine import LabSimulator
from .urdf import BodyGeometry, pioneer_urdf
from .world import Box, FloorPatch, LabWorld

__all__ = ["PyBulletLab", "quiet", "render_scene"]

WHEEL_TORQUE_LIMIT_N_M = 6.0
"""Motor torque limit at each wheel. A 9 kg robot on a 25 % grade (the P3-DX's rated
climb) needs ~1 N m per wheel; the margin lets it take the bumps at speed."""
SETTLE_S = 0.25
"""Let the robot come to rest on its wheels before t = 0 (not logged)."""
GRID_LINE_WIDTH_M = 0.012
ROBOT_GROUP = 4
"""Collision-filter bit of the robot's links (the world keeps Bullet's default groups)."""


@contextlib.contextmanager
def quiet():
    """Silence file descriptors 1 and 2 (C-level prints) for the duration of the block."""
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    saved = [os.dup(1), os.dup(2)]
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        yield
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            os.close(fd)


def _pybullet():
    with quiet():
        import pybullet

    return pybullet


class PyBulletLab(LabSimulator):
    """The simulated lab on the Bullet physics engine.

    Same constructor and methods as :class:`~.engine.LabSimulator`; call :meth:`close`
    (or use ``with``) to free the physics server.
    """

    engine_name = "pybullet"

    # ------------------------------------------------------------------ scene
    def _setup(self) -> None:
        p = self._p = _pybullet()
        with quiet():
            self._cid = p.connect(p.DIRECT)
        cid = self._cid
        p.setGravity(0, 0, -9.81, physicsClientId=cid)
        p.setTimeStep(self.dt_s, physicsClientId=cid)
        self.body_ids: dict[str, int] = {}
        self._build_world(self.world)
        self._build_robot()
        self._settle()

    def _build_world(self, w: LabWorld) -> None:
        p, cid = self._p, self._cid
        plane = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=cid)
        sx, sy = w.floor_size_m
        cx, cy = w.floor_centre_m
        floor_vis = p.createVisualShape(
            p.GEOM_BOX,
            halfExtents=[sx / 2, sy / 2, 0.0005],
            rgbaColor=[0.85, 0.85, 0.82, 1],
            visualFramePosition=[cx, cy, -0.0005],
            physicsClientId=cid,
        )
        floor = p.createMultiBody(0, plane, floor_vis, physicsClientId=cid)
        p.changeDynamics(floor, -1, lateralFriction=w.floor_friction, physicsClientId=cid)
        self.body_ids["floor"] = floor
        self._grid(w)
        for patch in w.patches:
            body = self._slab(patch)
            dyn = {
                "lateralFriction": patch.lateral_friction,
                "rollingFriction": patch.rolling_friction,
            }
            if patch.contact_stiffness_n_m is not None:
                dyn["contactStiffness"] = patch.contact_stiffness_n_m
                dyn["contactDamping"] = patch.contact_damping_n_s_m or 0.0
            p.changeDynamics(body, -1, **dyn, physicsClientId=cid)
            self.body_ids[patch.name] = body
        for bump in w.bumps:
            half = [bump.length_m / 2, bump.width_m / 2, bump.height_m / 2]
            centre = [(bump.x0_m + bump.x1_m) / 2, (bump.y0_m + bump.y1_m) / 2, bump.height_m / 2]
            body = self._static_box(half, centre, bump.yaw_rad, (0.3, 0.3, 0.3, 1))
            p.changeDynamics(body, -1, lateralFriction=w.floor_friction, physicsClientId=cid)
            self.body_ids[bump.name] = body
        for box in (*w.wall_boxes(), *w.obstacles):
            self.body_ids[box.name] = self._box_body(box)
        for i, proj in enumerate(w.projectors):
            vis = p.createVisualShape(
                p.GEOM_BOX,
                halfExtents=[0.08, 0.05, 0.03],
                rgbaColor=[0.2, 0.2, 0.9, 1],
                physicsClientId=cid,
            )
            self.body_ids[f"projector_{i}"] = p.createMultiBody(
                0,
                -1,
                vis,
                basePosition=[proj.x_m, proj.y_m, w.ceiling_height_m - 0.03],
                baseOrientation=p.getQuaternionFromEuler([0, 0, proj.yaw_rad]),
                physicsClientId=cid,
            )

    def _slab(self, patch: FloorPatch) -> int:
        """A floor covering: a thin slab, its edges square or sloping down to the floor.

        A square edge is a step the tyre must climb by friction *at the edge*, which a
        wet patch does not give (a 1 mm step needs ~0.14): the robot would be trapped by
        its lip. Such a patch gets ramps of ``edge_ramp_m`` instead.
        """
        p, cid = self._p, self._cid
        x0, y0, x1, y1 = patch.x_min_m, patch.y_min_m, patch.x_max_m, patch.y_max_m
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        hx, hy, t = (x1 - x0) / 2, (y1 - y0) / 2, patch.thickness_m
        if patch.edge_ramp_m <= 0:
            return self._static_box([hx, hy, t / 2], [cx, cy, t / 2], 0.0, patch.color_rgba)
        ramp = min(patch.edge_ramp_m, hx / 2, hy / 2)
        corners = [(1, 1), (-1, 1), (-1, -1), (1, -1)]
        vertices = [[sx * hx, sy * hy, 0.0] for sx, sy in corners] + [
            [sx * (hx - ramp), sy * (hy - ramp), t] for sx, sy in corners
        ]
        col = p.createCollisionShape(p.GEOM_MESH, vertices=vertices, physicsClientId=cid)
        vis = p.createVisualShape(
            p.GEOM_BOX,
            halfExtents=[hx - ramp / 2, hy - ramp / 2, t / 2],
            visualFramePosition=[0, 0, t / 2],
            rgbaColor=list(patch.color_rgba),
            physicsClientId=cid,
        )
        body = p.createMultiBody(0, col, vis, basePosition=[cx, cy, 0.0], physicsClientId=cid)
        # Bullet inflates a convex hull by its collision margin, which would put a lip of
        # that height back at the foot of the ramp: sink the slab by the margin.
        margin = p.getDynamicsInfo(body, -1, physicsClientId=cid)[11]
        p.resetBasePositionAndOrientation(
            body, [cx, cy, -margin], [0, 0, 0, 1], physicsClientId=cid
        )
        return body

    def _grid(self, w: LabWorld) -> None:
        p, cid = self._p, self._cid
        (x0, y0), (x1, y1) = w.floor_min_m, w.floor_max_m
        g = w.grid_spacing_m
        xs = np.arange(math.ceil(x0 / g) * g, x1 + 1e-9, g)
        ys = np.arange(math.ceil(y0 / g) * g, y1 + 1e-9, g)
        colour = [0.15, 0.15, 0.15, 1]
        along_y = p.createVisualShape(
            p.GEOM_BOX,
            halfExtents=[GRID_LINE_WIDTH_M / 2, (y1 - y0) / 2, 0.0002],
            rgbaColor=colour,
            physicsClientId=cid,
        )
        along_x = p.createVisualShape(
            p.GEOM_BOX,
            halfExtents=[(x1 - x0) / 2, GRID_LINE_WIDTH_M / 2, 0.0002],
            rgbaColor=colour,
            physicsClientId=cid,
        )
        for x in xs:
            p.createMultiBody(0, -1, along_y, [x, (y0 + y1) / 2, 0.0002], physicsClientId=cid)
        for y in ys:
            p.createMultiBody(0, -1, along_x, [(x0 + x1) / 2, y, 0.0002], physicsClientId=cid)

    def _static_box(self, half, centre, yaw, rgba) -> int:
        p, cid = self._p, self._cid
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=cid)
        vis = p.createVisualShape(
            p.GEOM_BOX, halfExtents=half, rgbaColor=list(rgba), physicsClientId=cid
        )
        body = p.createMultiBody(
            0,
            col,
            vis,
            basePosition=centre,
            baseOrientation=p.getQuaternionFromEuler([0, 0, yaw]),
            physicsClientId=cid,
        )
        return body

    def _box_body(self, box: Box) -> int:
        half = [s / 2 for s in box.size_m]
        return self._static_box(
            half, [box.x_m, box.y_m, box.size_m[2] / 2], box.yaw_rad, (0.55, 0.5, 0.4, 1)
        )

    def _build_robot(self) -> None:
        p, cid = self._p, self._cid
        rt = self.robot_true
        self._axle_height_m = (rt.left_diameter_m + rt.right_diameter_m) / 4.0
        x, y, th = self.start_pose
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "pioneer3dx.urdf"
            path.write_text(pioneer_urdf(rt, BodyGeometry()), encoding="utf-8")
            with quiet():
                robot = p.loadURDF(
                    str(path),
                    basePosition=[x, y, self._axle_height_m + 0.002],
                    baseOrientation=p.getQuaternionFromEuler([0, 0, th]),
                    flags=p.URDF_USE_INERTIA_FROM_FILE,
                    physicsClientId=cid,
                )
        self.robot_id = robot
        joints = {
            p.getJointInfo(robot, j, physicsClientId=cid)[1].decode(): j
            for j in range(p.getNumJoints(robot, physicsClientId=cid))
        }
        self._wheels = [joints["left_wheel_joint"], joints["right_wheel_joint"]]
        caster = joints["caster_joint"]
        for j in self._wheels:
            p.changeDynamics(
                robot,
                j,
                lateralFriction=1.0,
                spinningFriction=0.001,
                rollingFriction=0.0,
                physicsClientId=cid,
            )
        p.changeDynamics(robot, caster, lateralFriction=0.0, physicsClientId=cid)
        # The robot gets a collision group of its own, so sonar rays can skip it.
        for link in (-1, *self._wheels, caster):
            p.setCollisionFilterGroupMask(robot, link, ROBOT_GROUP, -1, physicsClientId=cid)
        p.changeDynamics(robot, -1, lateralFriction=0.0, physicsClientId=cid)
        info = p.getDynamicsInfo(robot, -1, physicsClientId=cid)
        self._com_inv = p.invertTransform(info[3], info[4])

    def _settle(self) -> None:
        p, cid = self._p, self._cid
        self._set_wheel_rates((0.0, 0.0))
        for _ in range(round(SETTLE_S * self.physics_rate_hz)):
            p.stepSimulation(physicsClientId=cid)
        # The wheel angles count from here: t = 0 is the settled robot.
        self._angle0 = np.array(
            [s[0] for s in p.getJointStates(self.robot_id, self._wheels, physicsClientId=cid)]
        )

    def _set_wheel_rates(self, rates) -> None:
        p = self._p
        p.setJointMotorControlArray(
            self.robot_id,
            self._wheels,
            p.VELOCITY_CONTROL,
            targetVelocities=[float(rates[0]), float(rates[1])],
            forces=[WHEEL_TORQUE_LIMIT_N_M, WHEEL_TORQUE_LIMIT_N_M],
            physicsClientId=self._cid,
        )

    # ------------------------------------------------------------------ state
    def _state(self) -> np.ndarray:
        """Truth row: base-frame pose, body yaw rate, wheel angles since t = 0."""
        p, cid, rid = self._p, self._cid, self.robot_id
        pos, orn = p.getBasePositionAndOrientation(rid, physicsClientId=cid)
        link_pos, link_orn = p.multiplyTransforms(pos, orn, *self._com_inv)
        qx, qy, qz, qw = link_orn
        yaw = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
        _, ang = p.getBaseVelocity(rid, physicsClientId=cid)
        # The gyro measures about the body's own z axis, which tilts on a bump.
        zx, zy, zz = 2 * (qx * qz + qw * qy), 2 * (qy * qz - qw * qx), 1 - 2 * (qx * qx + qy * qy)
        yaw_rate = ang[0] * zx + ang[1] * zy + ang[2] * zz
        js = p.getJointStates(rid, self._wheels, physicsClientId=cid)
        return np.array(
            [
                link_pos[0],
                link_pos[1],
                yaw,
                yaw_rate,
                js[0][0] - self._angle0[0],
                js[1][0] - self._angle0[1],
            ]
        )

    def _initial_state(self):
        s = self._state()
        return s[:3].copy(), s

    def _advance(self, wheel_rate_targets: np.ndarray) -> np.ndarray:
        # The state is read only at the steps a sensor samples (``self.need``) and at
        # the last one: reading it costs a sixth of a step. Other rows stay NaN.
        p, cid = self._p, self._cid
        n = len(wheel_rate_targets)
        need = self.need if self.need is not None else np.ones(n, dtype=bool)
        need[-1] = True
        out = np.full((n, 6), np.nan)
        last = None
        for i, rates in enumerate(wheel_rate_targets.tolist()):
            if rates != last:  # the motors keep their target until told otherwise
                self._set_wheel_rates(rates)
                last = rates
            p.stepSimulation(physicsClientId=cid)
            if need[i]:
                out[i] = self._state()
        return out

    def _ray_cast(self, origins, directions, max_range_m):
        """Horizontal rays at sonar height (0.2 m) with Bullet's ``rayTestBatch``."""
        p, cid = self._p, self._cid
        o = np.asarray(origins, dtype=float)
        d = np.asarray(directions, dtype=float)
        z = np.full((len(o), 1), 0.2)
        starts = np.hstack([o, z])
        ends = np.hstack([o + d * max_range_m, z])
        hits = p.rayTestBatch(
            starts.tolist(),
            ends.tolist(),
            collisionFilterMask=0xFFFF ^ ROBOT_GROUP,
            physicsClientId=cid,
        )
        frac = np.array([h[2] if h[0] != -1 else 1.0 for h in hits])
        return frac * max_range_m

    def render(self, width: int = 640, height: int = 480, **view) -> np.ndarray:
        """An offscreen image of the scene (RGB, uint8); see :func:`render_scene`."""
        return render_scene(self, width, height, **view)

    def close(self) -> None:
        if getattr(self, "_cid", None) is not None:
            with quiet():
                self._p.disconnect(physicsClientId=self._cid)
            self._cid = None

    def __del__(self):
        with contextlib.suppress(Exception):
            self.close()


def render_scene(
    sim: PyBulletLab,
    width: int = 640,
    height: int = 480,
    target=None,
    distance_m: float = 5.5,
    yaw_deg: float = 35.0,
    pitch_deg: float = -50.0,
    fov_deg: float = 50.0,
) -> np.ndarray:
    """Render the lab with Bullet's software renderer (no display or GPU needed).

    Returns an (height, width, 3) uint8 RGB image. Camera angles in degrees, as
    PyBullet takes them (an edge of the API).
    """
    p, cid = sim._p, sim._cid
    target = list(target) if target is not None else [*sim.world.floor_centre_m, 0.0]
    view = p.computeViewMatrixFromYawPitchRoll(
        target, distance_m, yaw_deg, pitch_deg, 0.0, 2, physicsClientId=cid
    )
    proj = p.computeProjectionMatrixFOV(fov_deg, width / height, 0.05, 30.0, physicsClientId=cid)
    with quiet():
        _, _, rgba, _, _ = p.getCameraImage(
            width,
            height,
            view,
            proj,
            renderer=p.ER_TINY_RENDERER,
            shadow=0,
            physicsClientId=cid,
        )
    return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3]
