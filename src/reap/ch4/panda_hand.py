"""A floating Franka Panda hand, built from the meshes pybullet_data ships.

The thesis simulates the gripper alone, held by a fixed constraint at the flange, with
no arm (§4.2).  pybullet_data only has the whole arm (`franka_panda/panda.urdf`), so
this module writes the hand-and-fingers part of that file as its own URDF.  The
collision meshes serve as visual meshes too: they are ~20x lighter, and the tiny
renderer's cost is dominated by robot triangles (ENVIRONMENT.md).
"""

from __future__ import annotations

import functools
import os
from pathlib import Path

import pybullet_data

from reap.core.io import process_temp_file

FINGER_TRAVEL = 0.04  # metres per finger, from panda.urdf
FINGER_ORIGIN_Z = 0.0584  # finger joint origin in the hand frame
GRASP_POINT_Z = 0.105  # panda_grasptarget: between the finger pads


def _urdf_text(mesh_dir: str, finger_friction: float) -> str:
    hand = os.path.join(mesh_dir, "hand.obj")
    finger = os.path.join(mesh_dir, "finger.obj")
    contact = (
        f'<contact><friction_anchor/><stiffness value="30000.0"/><damping value="1000.0"/>'
        f'<spinning_friction value="0.01"/><lateral_friction value="{finger_friction}"/></contact>'
    )
    inertia = '<inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/>'
    finger_link = """
  <link name="panda_{side}finger">{contact}
    <inertial><origin xyz="0 {sign}0.01 0.02"/><mass value="0.1"/>{inertia}</inertial>
    <visual><origin rpy="0 0 {yaw}"/><geometry><mesh filename="{finger}"/></geometry>
      <material name="finger"><color rgba="0.75 0.75 0.78 1"/></material></visual>
    <collision><origin rpy="0 0 {yaw}"/><geometry><mesh filename="{finger}"/></geometry></collision>
  </link>"""
    left = finger_link.format(side="left", sign="", yaw=0, contact=contact, inertia=inertia, finger=finger)
    right = finger_link.format(
        side="right", sign="-", yaw=3.14159265359, contact=contact, inertia=inertia, finger=finger
    )
    joint = """
  <joint name="panda_finger_joint{n}" type="prismatic">
    <parent link="panda_hand"/><child link="panda_{side}finger"/>
    <origin xyz="0 0 {z}"/><axis xyz="0 {sign}1 0"/>
    <limit effort="20" lower="0.0" upper="{travel}" velocity="0.2"/>
  </joint>"""
    return f"""<?xml version="1.0"?>
<robot name="panda_hand">
  <link name="panda_hand">
    <inertial><origin xyz="0 0 0"/><mass value="0.81"/>{inertia}</inertial>
    <visual><geometry><mesh filename="{hand}"/></geometry>
      <material name="hand"><color rgba="0.95 0.95 0.95 1"/></material></visual>
    <collision><geometry><mesh filename="{hand}"/></geometry></collision>
  </link>{left}{right}{joint.format(n=1, side="left", sign="", z=FINGER_ORIGIN_Z, travel=FINGER_TRAVEL)}{joint.format(n=2, side="right", sign="-", z=FINGER_ORIGIN_Z, travel=FINGER_TRAVEL)}
</robot>
"""


@functools.lru_cache(maxsize=8)
def hand_urdf_path(finger_friction: float = 1.0) -> str:
    """Path of the generated hand URDF (written once per process and friction value)."""
    mesh_dir = os.path.join(pybullet_data.getDataPath(), "franka_panda", "meshes", "collision")
    text = _urdf_text(mesh_dir, finger_friction)
    return process_temp_file("reap_panda_hand_", ".urdf", lambda path: Path(path).write_text(text))
