"""The xArm6 of chapter 5 with a two-finger gripper, built for a cheap eye-in-hand render.

The arm is pybullet_data's `xarm/xarm6_robot.urdf` (the same links and joints as
`xarm6_with_gripper.urdf`) with its visual meshes removed: the camera sits above the
end-effector looking down past the fingers, so no arm link is ever in view, and the STL
meshes cost the tiny renderer most of its time (~60 frames/s with them, >1,000 without;
see ENVIRONMENT.md).  The arm keeps its convex collision meshes and is driven through
`calculateInverseKinematics`, so joint limits and reach are those of the real robot.

The xArm gripper of pybullet_data is a six-link four-bar linkage held together by
`mimic` joints, which pybullet does not enforce, and its STL meshes are as heavy as the
arm's.  It is replaced by its functional equivalent: a box body and two prismatic finger
pads with the xArm gripper's stroke (0-84 mm) and TCP offset (172 mm from the flange).
Each pad is driven by a velocity motor whose force limit is the grip-force limit, so a
stalled pad squeezes with exactly that force, as the real gripper's current regulation.
"""

from __future__ import annotations

import functools
import os
import re
from pathlib import Path

import pybullet_data

from reap.core.io import process_temp_file
from reap.sims.xarm.mockups import FINGER_FRICTION

TCP_OFFSET = 0.172  # m, flange to the point between the pads (xArm gripper TCP)
FINGER_TRAVEL = 0.042  # m per pad (84 mm full opening)
PAD_LENGTH = 0.050  # along the gripper axis
PAD_WIDTH = 0.022  # across the closing axis
PAD_THICKNESS = 0.010
PAD_BELOW_TCP = 0.015  # the pads' tips reach this far past the TCP
BODY_LENGTH = 0.110  # gripper body, flange to the pads' roots
BODY_SIZE = (0.040, 0.100)  # x, y (the closing axis is y)
ARM_JOINT_NAMES = tuple(f"joint{i}" for i in range(1, 7))
FINGER_JOINT_NAMES = ("left_pad_joint", "right_pad_joint")
TCP_LINK_NAME = "tcp"
GRIPPER_LINK_NAME = "gripper_body"
ARM_EFFORT = (50.0, 50.0, 32.0, 32.0, 32.0, 20.0)  # N m, from the URDF's joint limits
INVISIBLE_VISUAL = '<visual><geometry><sphere radius="0.0001"/></geometry></visual>'


def _gripper_xml(friction: float) -> str:
    pad_z = TCP_OFFSET + PAD_BELOW_TCP - PAD_LENGTH / 2  # pad centre below the flange
    root_z = TCP_OFFSET + PAD_BELOW_TCP - PAD_LENGTH  # where the pads hang from
    contact = (
        f'<contact><lateral_friction value="{friction}"/><spinning_friction value="0.003"/>'
        f'<stiffness value="30000.0"/><damping value="1000.0"/><friction_anchor/></contact>'
    )
    tiny = (
        '<inertial><mass value="0.001"/><inertia ixx="1e-8" iyy="1e-8" izz="1e-8" ixy="0" ixz="0" iyz="0"/></inertial>'
    )
    pad_inertia = '<inertia ixx="2e-5" iyy="2e-5" izz="5e-6" ixy="0" ixz="0" iyz="0"/>'
    bx, by = BODY_SIZE

    def pad(side: str, sign: int) -> str:
        y = sign * PAD_THICKNESS / 2
        box = f'<box size="{PAD_WIDTH} {PAD_THICKNESS} {PAD_LENGTH}"/>'
        return f"""
  <link name="{side}_pad">{contact}
    <inertial><origin xyz="0 {y} {pad_z - root_z}"/><mass value="0.05"/>{pad_inertia}</inertial>
    <visual><origin xyz="0 {y} {pad_z - root_z}"/><geometry>{box}</geometry>
      <material name="pad"><color rgba="0.22 0.22 0.24 1"/></material></visual>
    <collision><origin xyz="0 {y} {pad_z - root_z}"/><geometry>{box}</geometry></collision>
  </link>
  <joint name="{side}_pad_joint" type="prismatic">
    <parent link="{GRIPPER_LINK_NAME}"/><child link="{side}_pad"/><origin xyz="0 0 {root_z}"/>
    <axis xyz="0 {sign} 0"/><limit lower="0" upper="{FINGER_TRAVEL}" effort="50" velocity="0.2"/>
  </joint>"""

    return f"""
  <link name="{GRIPPER_LINK_NAME}">
    <inertial><origin xyz="0 0 {BODY_LENGTH / 2}"/><mass value="0.6"/>
      <inertia ixx="5e-4" iyy="4e-4" izz="3e-4" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 {BODY_LENGTH / 2}"/><geometry><box size="{bx} {by} {BODY_LENGTH}"/></geometry>
      <material name="body"><color rgba="0.85 0.86 0.88 1"/></material></visual>
    <collision><origin xyz="0 0 {BODY_LENGTH / 2}"/><geometry><box size="{bx} {by} {BODY_LENGTH}"/></geometry></collision>
  </link>
  <joint name="gripper_fix" type="fixed">
    <parent link="link6"/><child link="{GRIPPER_LINK_NAME}"/><origin xyz="0 0 0"/>
  </joint>{pad("left", 1)}{pad("right", -1)}
  <link name="{TCP_LINK_NAME}">{tiny}</link>
  <joint name="tcp_fix" type="fixed">
    <parent link="{GRIPPER_LINK_NAME}"/><child link="{TCP_LINK_NAME}"/><origin xyz="0 0 {TCP_OFFSET}"/>
  </joint>
"""


def robot_urdf_text(finger_friction: float = FINGER_FRICTION) -> str:
    """xarm6_robot.urdf without visuals or ROS-only tags, plus the simplified gripper."""
    root = os.path.join(pybullet_data.getDataPath(), "xarm")
    with open(os.path.join(root, "xarm6_robot.urdf")) as handle:
        text = handle.read()
    # A link without a visual is drawn with its collision shape; a speck keeps the arm unseen.
    text = re.sub(r"<visual>.*?</visual>", INVISIBLE_VISUAL, text, flags=re.S)
    text = re.sub(r"<(transmission|gazebo)\b.*?</\1>", "", text, flags=re.S)
    # link6's collision shape is its visual STL; its convex decomposition is as good and lighter.
    text = text.replace("visual/link6.stl", "collision/link6_vhacd.obj")
    text = text.replace("package://xarm_description/", os.path.join(root, "xarm_description") + "/")
    return text.replace("</robot>", _gripper_xml(finger_friction) + "</robot>")


@functools.lru_cache(maxsize=4)
def robot_urdf_path(finger_friction: float = FINGER_FRICTION) -> str:
    """Path of the generated robot URDF (written once per process and friction value)."""
    text = robot_urdf_text(finger_friction)
    return process_temp_file("reap_xarm6_", ".urdf", lambda path: Path(path).write_text(text))


def joint_indices(client, body: int) -> dict[str, int]:
    """Joint (and child-link) index of every named joint and link of the loaded robot."""
    names = {}
    for index in range(client.getNumJoints(body)):
        info = client.getJointInfo(body, index)
        names[info[1].decode()] = index
        names[info[12].decode()] = index
    return names
