"""The laboratory of the thesis as data: floor, grid, ceiling, projectors, floor defects.

One plain description that both engines read: :mod:`.pybullet_lab` turns every item
into a body of the physics scene, :mod:`.kinematic` uses the obstacles and walls for
sonar ray casts and ignores the floor defects (it is the flat-floor twin).

Frame: the room frame of the thesis's experiments (Sec. 4.9.1, Fig. 32-33). The origin
is the home position under the midpoint of the projector's two ceiling spots; the
robot's experiment-1 lines run 3 m along +x, +y and the 45 deg diagonal, so the 4 m x
4 m floor spans -0.5 .. 3.5 m in both axes. Lengths in metres, angles in radians.

The thesis lists the non-systematic error sources the scene reproduces (Sec. 2.1.2.1):
travel over uneven floor such as carpet, over bumps and cracks, and wheel slip on a
slippery surface. Where the thesis gives no size (it gives none for these), the value
here is a stated choice.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

__all__ = [
    "Box",
    "Bump",
    "FloorPatch",
    "LabWorld",
    "ProjectorSpec",
    "thesis_lab",
    "umbmark_hall",
]


@dataclass(frozen=True)
class Box:
    """An axis-aligned obstacle (or wall) standing on the floor.

    ``x_m, y_m`` is the centre of its footprint; ``size_m`` its (length along x, width
    along y, height). ``yaw_rad`` turns it about its centre.
    """

    x_m: float
    y_m: float
    size_m: tuple[float, float, float]
    yaw_rad: float = 0.0
    name: str = "box"

    def corners_xy(self) -> list[tuple[float, float]]:
        """Footprint corners, anticlockwise (for 2-D ray casts)."""
        hx, hy = self.size_m[0] / 2.0, self.size_m[1] / 2.0
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return [
            (self.x_m + c * px - s * py, self.y_m + s * px + c * py)
            for px, py in ((hx, hy), (-hx, hy), (-hx, -hy), (hx, -hy))
        ]

    def segments(self) -> list[tuple[float, float, float, float]]:
        """The footprint's four edges as (x0, y0, x1, y1)."""
        c = self.corners_xy()
        return [(*c[i], *c[(i + 1) % 4]) for i in range(4)]


@dataclass(frozen=True)
class Bump:
    """A long low obstacle the wheels drive over: a cable cover, a door sill, a crack's lip.

    A straight ridge from ``(x0_m, y0_m)`` to ``(x1_m, y1_m)``, ``width_m`` wide and
    ``height_m`` high. A floor crack is modelled as a ridge too: the part of a crack a
    195 mm wheel feels is the raised edge of the displaced slab (a 1 cm wide gap lets the
    wheel dip by only r - sqrt(r^2 - (w/2)^2) = 0.13 mm).
    """

    x0_m: float
    y0_m: float
    x1_m: float
    y1_m: float
    height_m: float = 0.010
    width_m: float = 0.04
    name: str = "bump"

    @property
    def length_m(self) -> float:
        return math.hypot(self.x1_m - self.x0_m, self.y1_m - self.y0_m)

    @property
    def yaw_rad(self) -> float:
        return math.atan2(self.y1_m - self.y0_m, self.x1_m - self.x0_m)


@dataclass(frozen=True)
class FloorPatch:
    """A rectangle of floor covering with its own contact properties.

    ``lateral_friction`` is the Coulomb coefficient PyBullet uses for the wheel-floor
    contact; ``rolling_friction`` (m) resists rolling (carpet pile); a finite
    ``contact_stiffness_n_m`` lets the wheels sink (a soft covering), so the effective
    rolling radius, and with it the odometry scale, changes.
    """

    x_min_m: float
    y_min_m: float
    x_max_m: float
    y_max_m: float
    thickness_m: float = 0.002
    lateral_friction: float = 1.0
    rolling_friction: float = 0.0
    contact_stiffness_n_m: float | None = None
    contact_damping_n_s_m: float | None = None
    edge_ramp_m: float = 0.0
    """Run of a ramp from the floor up to the covering (0: a square edge, a step).
    A film of water has no lip; a carpet's edge is a step the tyres climb."""
    color_rgba: tuple[float, float, float, float] = (0.6, 0.6, 0.6, 1.0)
    name: str = "patch"

    def contains(self, x_m, y_m):
        return (self.x_min_m <= x_m <= self.x_max_m) & (self.y_min_m <= y_m <= self.y_max_m)


@dataclass(frozen=True)
class ProjectorSpec:
    """Where a Northstar projector hangs (thesis Sec. 2.1.2.2, Fig. 6-9).

    Its two IR spots lie on the ceiling centred above ``(x_m, y_m)``, spot 1 to spot 2
    along ``yaw_rad``: the origin and +x of its room frame. ``room`` is the room id of
    its spot pair (10 room ids). The spot separation is a detector-model parameter
    (``NorthstarParams.spot_separation_m``).
    """

    x_m: float = 0.0
    y_m: float = 0.0
    yaw_rad: float = 0.0
    room: int = 0


@dataclass(frozen=True)
class LabWorld:
    """Everything in the room that the robot or its sensors can meet."""

    floor_min_m: tuple[float, float] = (-0.5, -0.5)
    """Corner of the 4 m x 4 m floor (thesis Sec. 4.9.3) nearest to -x, -y."""
    floor_size_m: tuple[float, float] = (4.0, 4.0)
    """Floor extent along x and y (thesis: 4 m x 4 m laboratory floor)."""
    grid_spacing_m: float = 0.5
    """Ground-truth grid drawn on the floor (thesis Fig. 32: 0.5 m squares)."""
    ceiling_height_m: float = 2.44
    """Floor-to-ceiling height; 2.44 m (8 ft) is the height Northstar's coverage is quoted for."""
    floor_friction: float = 0.9
    """Wheel-floor Coulomb friction of the bare floor (rubber on vinyl tiles)."""
    wall_height_m: float = 0.5
    """Height of the walls around the floor (tall enough for the sonars at 0.2 m)."""
    walls: bool = True
    projectors: tuple[ProjectorSpec, ...] = (ProjectorSpec(),)
    """One projector above the origin, as in the thesis's experiments."""
    bumps: tuple[Bump, ...] = ()
    patches: tuple[FloorPatch, ...] = ()
    obstacles: tuple[Box, ...] = ()

    @property
    def floor_max_m(self) -> tuple[float, float]:
        return (
            self.floor_min_m[0] + self.floor_size_m[0],
            self.floor_min_m[1] + self.floor_size_m[1],
        )

    @property
    def floor_centre_m(self) -> tuple[float, float]:
        return (
            self.floor_min_m[0] + self.floor_size_m[0] / 2.0,
            self.floor_min_m[1] + self.floor_size_m[1] / 2.0,
        )

    def wall_boxes(self, thickness_m: float = 0.1) -> tuple[Box, ...]:
        """The four walls as boxes just outside the floor (empty when ``walls`` is off)."""
        if not self.walls:
            return ()
        (x0, y0), (x1, y1) = self.floor_min_m, self.floor_max_m
        cx, cy = self.floor_centre_m
        lx, ly = self.floor_size_m[0] + 2 * thickness_m, self.floor_size_m[1] + 2 * thickness_m
        h, t = self.wall_height_m, thickness_m
        return (
            Box(cx, y0 - t / 2, (lx, t, h), name="wall_south"),
            Box(cx, y1 + t / 2, (lx, t, h), name="wall_north"),
            Box(x0 - t / 2, cy, (t, ly, h), name="wall_west"),
            Box(x1 + t / 2, cy, (t, ly, h), name="wall_east"),
        )

    def segments(self) -> list[tuple[float, float, float, float]]:
        """Every vertical face a sonar can see, as 2-D segments (walls and obstacles)."""
        return [s for b in (*self.wall_boxes(), *self.obstacles) for s in b.segments()]

    def flat(self) -> LabWorld:
        """The same room with a perfect floor: no bumps, cracks, slippery patch or carpet."""
        return replace(self, bumps=(), patches=())

    def inside(self, x_m: float, y_m: float, margin_m: float = 0.0) -> bool:
        (x0, y0), (x1, y1) = self.floor_min_m, self.floor_max_m
        return x0 + margin_m <= x_m <= x1 - margin_m and y0 + margin_m <= y_m <= y1 - margin_m


SLIPPERY_FRICTION = 0.03
"""A wet, polished patch: a drive wheel carries ~40 N of the robot's 88 N, so speeding
up at the 0.3 m/s^2 ramp needs a friction of ~0.035 there: the wheels spin whenever the
robot speeds up, brakes or turns on the patch (Coulomb friction has no creep: at
constant speed a wheel does not slip however smooth the floor)."""
CARPET_ROLLING_FRICTION_M = 0.004
CARPET_STIFFNESS_N_M = 4.0e4
"""About 1 mm of sink under a 45 N wheel load (pile carpet)."""


def thesis_lab() -> LabWorld:
    """The thesis's laboratory with every non-systematic error source of Sec. 2.1.2.1.

    Placed so that each experiment path meets some of them: a cable cover across the
    y axis, a slab crack across the x axis and the diagonal, carpet at the far end of
    the experiment-2 area and a slippery patch on its way back, as wide as the robot's
    track so both wheels meet it together (one wheel on ice and one on the floor
    traps a robot that steers by its wheel speeds); one obstacle (a bin) in a corner
    for the sonars.
    """
    return LabWorld(
        bumps=(
            Bump(-0.45, 1.55, 0.6, 1.55, height_m=0.010, width_m=0.05, name="cable_cover"),
            Bump(2.05, -0.45, 2.05, 3.45, height_m=0.004, width_m=0.02, name="crack"),
        ),
        patches=(
            FloorPatch(
                2.2,
                1.0,
                2.8,
                1.5,
                thickness_m=0.001,
                lateral_friction=SLIPPERY_FRICTION,
                edge_ramp_m=0.10,
                color_rgba=(0.55, 0.75, 0.95, 1.0),
                name="slippery",
            ),
            FloorPatch(
                0.6,
                2.45,
                2.9,
                3.45,
                thickness_m=0.006,
                lateral_friction=1.1,
                rolling_friction=CARPET_ROLLING_FRICTION_M,
                contact_stiffness_n_m=CARPET_STIFFNESS_N_M,
                contact_damping_n_s_m=2.0e3,
                color_rgba=(0.65, 0.35, 0.3, 1.0),
                name="carpet",
            ),
        ),
        obstacles=(Box(3.2, 3.2, (0.3, 0.3, 0.6), name="bin"),),
    )


def umbmark_hall() -> LabWorld:
    """A flat 6 m x 10 m hall without walls for the 4 m UMBmark squares (Borenstein 1996).

    The thesis's 4 m x 4 m floor cannot hold a 4 m square with the robot on it; the
    square starts at the origin and runs into +x, +y (ccw) or +x, -y (cw).
    """
    return LabWorld(floor_min_m=(-1.0, -5.0), floor_size_m=(6.0, 10.0), walls=False)
