"""The chapter-6 gantry and its soft gripper as pybullet loads them: URDF text written from
the mechanics of ``reap.ch6.gripper`` (its geometry, joint order and limits, and
``SoftGripperParams``), kept in a temporary file per parameter set, and loaded with the
finger segments' inertia set explicitly.

The joints are written in the order ``reap.ch6.gripper``'s joint indices assume (prismatic x, y, z,
the twist, then per finger curl, sway and the bends), because the multibody's joint and
link indices are that order.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

from reap.ch6.gripper import (
    FINGER_ANGLES,
    FINGER_RADIUS,
    FINGER_SEGMENT_LINKS,
    FINGER_SEGMENTS,
    PALM_ABOVE_TCP,
    PALM_RADIUS,
    PALM_RING_RADIUS,
    PALM_THICKNESS,
    SEGMENT_SPACING,
    SoftGripperParams,
    segment_inertia,
)
from reap.core.io import process_temp_file


def gantry_urdf(params: SoftGripperParams) -> str:
    """The URDF text of the gantry and its three segmented fingers for ``params``."""
    carriage = (
        '<inertial><mass value="0.1"/><inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial>'
    )
    tiny = (
        '<inertial><mass value="0.001"/><inertia ixx="1e-8" iyy="1e-8" izz="1e-8" ixy="0" ixz="0" iyz="0"/></inertial>'
    )
    m, spacing, radius = params.finger_mass / FINGER_SEGMENTS, SEGMENT_SPACING, FINGER_RADIUS
    i_across, _, i_axial = segment_inertia(params)  # pybullet recomputes it from the shape; see load_gantry
    contact = (
        f'<contact><lateral_friction value="{params.friction}"/><spinning_friction value="0.002"/>'
        f'<rolling_friction value="0.0"/></contact>'
    )
    # A segment's capsule runs from its joint to the next one (sphere centres on both), so
    # the bent chain stays one closed surface and the last sphere is the fingertip's.
    capsule = f'<capsule radius="{radius}" length="{spacing:.6f}"/>'
    palm_geometry = f'<cylinder radius="{PALM_RADIUS}" length="{PALM_THICKNESS}"/>'
    links = [
        f'<link name="frame">{carriage}</link>',
        f'<link name="x_carriage">{carriage}</link>',
        f'<link name="y_carriage">{carriage}</link>',
        f'<link name="z_slide">{carriage}</link>',
        f"""<link name="palm">
    <inertial><origin xyz="0 0 {PALM_THICKNESS / 2}"/><mass value="0.2"/>
      <inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 {PALM_THICKNESS / 2}"/><geometry>{palm_geometry}</geometry>
      <material name="palm"><color rgba="0.25 0.25 0.28 1"/></material></visual>
    <collision><origin xyz="0 0 {PALM_THICKNESS / 2}"/><geometry>{palm_geometry}</geometry></collision>
  </link>""",
    ]
    joints = [
        (
            '<joint name="gantry_x" type="prismatic"><parent link="frame"/><child link="x_carriage"/>'
            '<origin xyz="0 0 0"/><axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="500" velocity="1"/></joint>'
        ),
        (
            '<joint name="gantry_y" type="prismatic"><parent link="x_carriage"/><child link="y_carriage"/>'
            '<origin xyz="0 0 0"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="500" velocity="1"/></joint>'
        ),
        (
            '<joint name="gantry_z" type="prismatic"><parent link="y_carriage"/><child link="z_slide"/>'
            '<origin xyz="0 0 0"/><axis xyz="0 0 1"/><limit lower="-0.05" upper="0.6" effort="500" velocity="1"/></joint>'
        ),
        (
            f'<joint name="twist" type="revolute"><parent link="z_slide"/><child link="palm"/>'
            f'<origin xyz="0 0 {PALM_ABOVE_TCP:.6f}"/><axis xyz="0 0 1"/>'
            f'<limit lower="-7" upper="7" effort="50" velocity="5"/></joint>'
        ),
    ]
    lo_c, hi_c = params.curl_limits
    lo_s, hi_s = params.sway_limits
    lo_b, hi_b = params.bend_limits
    for i, phi in enumerate(FINGER_ANGLES):
        x, y = PALM_RING_RADIUS * math.cos(phi), PALM_RING_RADIUS * math.sin(phi)
        links.append(f'<link name="finger{i}_hinge">{tiny}</link>')
        for j in range(FINGER_SEGMENTS):
            links.append(f"""<link name="finger{i}_segment{j}">{contact}
    <inertial><origin xyz="0 0 {-spacing / 2}"/><mass value="{m}"/>
      <inertia ixx="{i_across:.3e}" iyy="{i_across:.3e}" izz="{i_axial:.3e}" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 {-spacing / 2}"/><geometry>{capsule}</geometry>
      <material name="silicone"><color rgba="0.62 0.70 0.80 1"/></material></visual>
    <collision><origin xyz="0 0 {-spacing / 2}"/><geometry>{capsule}</geometry></collision>
  </link>""")
        # Joint frame: x radial (outwards), y tangential.  Curl and bend about y move the
        # tip to -x (inwards) for positive angles; sway about x moves it along y.
        joints.append(
            f'<joint name="curl{i}" type="revolute"><parent link="palm"/><child link="finger{i}_hinge"/>'
            f'<origin xyz="{x:.6f} {y:.6f} 0" rpy="0 0 {phi:.6f}"/><axis xyz="0 1 0"/>'
            f'<limit lower="{lo_c}" upper="{hi_c}" effort="5" velocity="20"/></joint>'
        )
        joints.append(
            f'<joint name="sway{i}" type="revolute"><parent link="finger{i}_hinge"/>'
            f'<child link="finger{i}_segment0"/><origin xyz="0 0 0"/><axis xyz="1 0 0"/>'
            f'<limit lower="{lo_s}" upper="{hi_s}" effort="5" velocity="20"/></joint>'
        )
        for j in range(1, FINGER_SEGMENTS):
            joints.append(
                f'<joint name="bend{i}_{j}" type="revolute"><parent link="finger{i}_segment{j - 1}"/>'
                f'<child link="finger{i}_segment{j}"/><origin xyz="0 0 {-spacing:.6f}"/><axis xyz="0 1 0"/>'
                f'<limit lower="{lo_b}" upper="{hi_b}" effort="5" velocity="20"/></joint>'
            )
    body = "\n  ".join(links + joints)
    return f'<?xml version="1.0"?>\n<robot name="gantry_soft_gripper">\n  {body}\n</robot>\n'


@functools.lru_cache(maxsize=8)
def gantry_urdf_path(params: SoftGripperParams = SoftGripperParams()) -> str:
    """Path of the generated gantry URDF (written once per process and parameter set)."""
    text = gantry_urdf(params)
    return process_temp_file("reap_gantry_", ".urdf", lambda path: Path(path).write_text(text))


def load_gantry(client, params: SoftGripperParams = SoftGripperParams()) -> int:
    """Load the gantry into a pybullet client; its finger segments get `segment_inertia`.

    pybullet recomputes every link's inertia from its collision shape unless told
    otherwise; only the segments' inertia is set explicitly, so the rest of the gantry
    keeps pybullet's own.
    """
    body = client.loadURDF(gantry_urdf_path(params), useFixedBase=True)
    inertia = segment_inertia(params)
    for links in FINGER_SEGMENT_LINKS:
        for link in links:
            client.changeDynamics(body, link, localInertiaDiagonal=inertia)
    return body
