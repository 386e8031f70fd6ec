"""The Pioneer 3-DX as a URDF, generated from :class:`~indoorloc.robot.DiffDriveParams`.

Written here from the robot's published dimensions (facts.md), not copied from a
third-party model. The link frame ``base_link`` is the midpoint of the drive axle at
axle height: the point odometry tracks (thesis Eq. 2-7). Two driven wheels on
continuous joints about +y, each touching the floor through a sphere of the tyre's
radius (one contact point under the hub, where the wheelbase is measured: a cylinder's
contact patch wanders across the tread and makes the effective track a solver artefact,
and costs twice the time per step); a caster at the back, modelled as a frictionless sphere
fixed to the chassis (a swivel caster's only job in the thesis's list of error
sources is the contact it makes, and a sphere that cannot resist sideways motion
makes it without adding two more joints to simulate).

Per-wheel diameters and the wheelbase come from the parameters, so a *true* robot
that differs from the nominal one is one ``with_`` away.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..robot import DiffDriveParams

__all__ = ["BodyGeometry", "pioneer_urdf"]


@dataclass(frozen=True)
class BodyGeometry:
    """Chassis, wheel and caster dimensions not in :class:`DiffDriveParams`.

    Defaults describe a P3-DX: 9 kg in all (facts.md), body ~0.44 m long and ~0.24 m
    tall, wheels 47 mm wide, caster behind the axle.
    """

    wheel_width_m: float = 0.047
    """Tyre width (P3-DX: 47 mm)."""
    wheel_mass_kg: float = 0.5
    """One drive wheel with its hub (a share of the 9 kg total)."""
    caster_radius_m: float = 0.0375
    """Caster wheel radius (75 mm wheel)."""
    caster_x_m: float = -0.20
    """Caster contact point behind the axle."""
    caster_mass_kg: float = 0.1
    chassis_offset_x_m: float = -0.045
    """Chassis centre behind the axle (the P3-DX's axle sits forward of its middle)."""
    chassis_bottom_m: float = 0.06
    """Ground clearance of the chassis bottom."""
    chassis_height_m: float = 0.177
    """Chassis box height (top plate at ~0.237 m)."""
    side_clearance_m: float = 0.012
    """Gap between a tyre and the chassis side."""

    def chassis_size_m(self, params: DiffDriveParams) -> tuple[float, float, float]:
        width = params.wheelbase_m - self.wheel_width_m - 2 * self.side_clearance_m
        return (params.length_m - 0.04, width, self.chassis_height_m)

    def chassis_mass_kg(self, params: DiffDriveParams) -> float:
        return params.mass_kg - 2 * self.wheel_mass_kg - self.caster_mass_kg


def _box_inertia(m, lx, ly, lz):
    return m * (ly**2 + lz**2) / 12, m * (lx**2 + lz**2) / 12, m * (lx**2 + ly**2) / 12


def _cylinder_inertia(m, r, h):
    # axis along the joint (y): I_yy = m r^2 / 2; the two others m (3 r^2 + h^2) / 12
    side = m * (3 * r**2 + h**2) / 12
    return side, m * r**2 / 2, side


def _inertial(mass, xyz, ixx, iyy, izz):
    return (
        f'<inertial><origin xyz="{xyz}" rpy="0 0 0"/><mass value="{mass:.6g}"/>'
        f'<inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/>'
        "</inertial>"
    )


def _wheel_link(name: str, radius: float, width: float, mass: float) -> str:
    # URDF cylinders lie along z; roll them by 90 deg so the axis is the joint's y.
    geom = f'<geometry><cylinder radius="{radius:.6g}" length="{width:.6g}"/></geometry>'
    origin = '<origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>'
    # Bullet lets the loaded sphere sink ~0.3 mm, yet it rolls on its geometric radius
    # (measured within 0.001 %, checked by a test), so the contact radius is the tyre's.
    contact = f'<geometry><sphere radius="{radius:.6g}"/></geometry>'
    ixx, iyy, izz = _cylinder_inertia(mass, radius, width)
    return (
        f'<link name="{name}">{_inertial(mass, "0 0 0", ixx, iyy, izz)}'
        f'<visual>{origin}{geom}<material name="tyre"/></visual>'
        f"<collision>{contact}</collision></link>"
    )


def pioneer_urdf(params: DiffDriveParams, body: BodyGeometry | None = None) -> str:
    """URDF text of a differential-drive robot with the given (true) parameters.

    Joints ``left_wheel_joint`` and ``right_wheel_joint`` (continuous, axis +y, so a
    positive rate drives forward); link ``caster``; the base link's origin is the axle
    midpoint at axle height.
    """
    body = body or BodyGeometry()
    r_l, r_r = params.left_diameter_m / 2.0, params.right_diameter_m / 2.0
    r_axle = (r_l + r_r) / 2.0
    lx, ly, lz = body.chassis_size_m(params)
    cz = body.chassis_bottom_m + lz / 2.0 - r_axle  # chassis centre above the axle
    m_c = body.chassis_mass_kg(params)
    if m_c <= 0:
        raise ValueError(f"robot mass_kg {params.mass_kg} does not cover wheels and caster")
    chassis_xyz = f"{body.chassis_offset_x_m:.6g} 0 {cz:.6g}"
    box = f'<geometry><box size="{lx:.6g} {ly:.6g} {lz:.6g}"/></geometry>'
    c_origin = f'<origin xyz="{chassis_xyz}" rpy="0 0 0"/>'
    caster_z = body.caster_radius_m - r_axle
    caster_geom = f'<geometry><sphere radius="{body.caster_radius_m:.6g}"/></geometry>'
    caster_origin = f'<origin xyz="{body.caster_x_m:.6g} 0 {caster_z:.6g}" rpy="0 0 0"/>'
    half_b = params.wheelbase_m / 2.0
    w = body.wheel_width_m
    ci = _box_inertia(body.caster_mass_kg, 0.01, 0.01, 0.01)
    parts = [
        '<?xml version="1.0"?>',
        '<robot name="pioneer3dx_indoorloc">',
        '<material name="body"><color rgba="0.75 0.1 0.1 1"/></material>',
        '<material name="tyre"><color rgba="0.1 0.1 0.1 1"/></material>',
        '<material name="metal"><color rgba="0.7 0.7 0.7 1"/></material>',
        '<link name="base_link">',
        _inertial(m_c, chassis_xyz, *_box_inertia(m_c, lx, ly, lz)),
        f'<visual>{c_origin}{box}<material name="body"/></visual>',
        f"<collision>{c_origin}{box}</collision>",
        "</link>",
        _wheel_link("left_wheel", r_l, w, body.wheel_mass_kg),
        _wheel_link("right_wheel", r_r, w, body.wheel_mass_kg),
        '<link name="caster">',
        _inertial(body.caster_mass_kg, "0 0 0", *ci),
        f'<visual><origin xyz="0 0 0"/>{caster_geom}<material name="metal"/></visual>',
        f'<collision><origin xyz="0 0 0"/>{caster_geom}</collision>',
        "</link>",
    ]
    # A wheel of radius r sits with its centre r above the floor; the axle line is
    # level only when both radii match, which is the truth for unequal tyres too.
    for side, y, r in (("left", half_b, r_l), ("right", -half_b, r_r)):
        parts.append(
            f'<joint name="{side}_wheel_joint" type="continuous">'
            f'<parent link="base_link"/><child link="{side}_wheel"/>'
            f'<origin xyz="0 {y:.6g} {r - r_axle:.6g}" rpy="0 0 0"/><axis xyz="0 1 0"/>'
            "</joint>"
        )
    parts.append(
        '<joint name="caster_joint" type="fixed"><parent link="base_link"/>'
        f'<child link="caster"/>{caster_origin}</joint>'
    )
    parts.append("</robot>")
    return "\n".join(parts)
