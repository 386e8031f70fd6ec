"""The log format's schema: streams, columns, units and the rules a reader checks.

A log is a directory. Times are seconds, lengths metres, angles radians. Every stream
is optional except one source of motion (``odometry.csv`` or ``wheels.csv``).
Extra columns are kept as they are; they are never dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

FORMAT_VERSION = 1
"""Version written to and required in ``meta.toml``."""


@dataclass(frozen=True)
class Column:
    name: str
    unit: str
    description: str
    kind: str = "float"  # "float" | "int" | "str"
    required: bool = True
    angle: bool = False  # radians: checked for values that look like degrees
    rate: bool = False  # an angular rate in rad/s: checked for degrees per second


@dataclass(frozen=True)
class Stream:
    name: str
    file: str
    description: str
    columns: tuple[Column, ...]
    strictly_increasing: bool = True
    """Times must increase; False allows repeats (several sightings at one instant)."""
    timed: bool = True

    @property
    def required_columns(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.columns if c.required)

    def column(self, name: str) -> Column | None:
        return next((c for c in self.columns if c.name == name), None)


T = Column("t", "s", "time stamp, seconds (any epoch; increasing)")

STREAMS: dict[str, Stream] = {
    s.name: s
    for s in (
        Stream(
            "odometry",
            "odometry.csv",
            "body velocity from the wheels (or the commands, if that is all there is)",
            (
                T,
                Column("v", "m/s", "forward speed of the axle centre"),
                Column("omega", "rad/s", "yaw rate from the wheels", rate=True),
            ),
        ),
        Stream(
            "wheels",
            "wheels.csv",
            "per-wheel encoder counts (cumulative) or wheel speeds; one of the two layouts",
            (
                T,
                Column("ticks_left", "ticks", "cumulative count, left wheel", "int", False),
                Column("ticks_right", "ticks", "cumulative count, right wheel", "int", False),
                Column("v_left", "m/s", "left wheel rim speed", required=False),
                Column("v_right", "m/s", "right wheel rim speed", required=False),
            ),
        ),
        Stream(
            "gyro",
            "gyro.csv",
            "yaw-rate gyroscope (raw: bias and scale error included)",
            (T, Column("omega_z", "rad/s", "yaw rate about the vertical axis", rate=True)),
        ),
        Stream(
            "beacon",
            "beacon.csv",
            "absolute pose fixes such as Northstar's, in room coordinates",
            (
                T,
                Column("x", "m", "x of the sensor in the room frame"),
                Column("y", "m", "y of the sensor in the room frame"),
                Column("theta", "rad", "heading of the sensor", angle=True),
                Column("room", "-", "room / projector id", "int", False),
                Column("var_x", "m^2", "variance of x, if the sensor reports it", required=False),
                Column("var_y", "m^2", "variance of y", required=False),
                Column("var_theta", "rad^2", "variance of theta", required=False),
            ),
            strictly_increasing=False,
        ),
        Stream(
            "landmark_obs",
            "landmark_obs.csv",
            "range and bearing to known landmarks, from the sensor's mounting pose",
            (
                T,
                Column("landmark_id", "-", "id in landmarks.csv", "int"),
                Column("range", "m", "distance to the landmark"),
                Column("bearing", "rad", "direction to the landmark, anticlockwise", angle=True),
            ),
            strictly_increasing=False,
        ),
        Stream(
            "landmarks",
            "landmarks.csv",
            "map of landmark positions",
            (
                Column("landmark_id", "-", "landmark id", "int"),
                Column("x", "m", "x in the room frame"),
                Column("y", "m", "y in the room frame"),
            ),
            timed=False,
        ),
        Stream(
            "ground_truth",
            "ground_truth.csv",
            "reference pose of the base frame (simulator truth, motion capture, survey)",
            (
                T,
                Column("x", "m", "x in the room frame"),
                Column("y", "m", "y in the room frame"),
                Column("theta", "rad", "heading, anticlockwise from +x", angle=True),
            ),
        ),
    )
}

WHEEL_LAYOUTS = (("ticks_left", "ticks_right"), ("v_left", "v_right"))
MOTION_STREAMS = ("odometry", "wheels")

META_REQUIRED = {"format_version": int}
META_SECTIONS = ("robot", "sensors", "source")
MOUNT_FIELDS = ("x_m", "y_m", "theta_rad")


def schema_markdown() -> str:
    """The schema as a Markdown table (the book's appendix renders this)."""
    lines = [
        "| file | column | unit | required | description |",
        "|---|---|---|---|---|",
    ]
    for stream in STREAMS.values():
        for i, c in enumerate(stream.columns):
            file = f"`{stream.file}`" if i == 0 else ""
            req = "yes" if c.required else "optional"
            lines.append(f"| {file} | `{c.name}` | {c.unit} | {req} | {c.description} |")
    return "\n".join(lines)
