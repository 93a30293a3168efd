"""The chapter-6 gantry and its soft three-finger gripper, as one pybullet multibody.

Gantry.  The real robot (§6.2) moves along the shelf (x, wheels M1), across it (y,
slide M2) and down to the bed (z, slide M3); of the gripper's own motors only the
twist (M6) is used.  Here these are four position-servoed joints: prismatic x, y, z
and a revolute yaw, in that order.  The z joint's zero is the tool point (TCP) on the
soil, so its reading is the "encoder measurement of the z-coordinate" the models get.

Gripper.  Three silicone fingers hang from the palm at 120 degrees.  A real pneumatic
finger has no joints and no proprioception; its bending is modelled by two compliant
joints at the finger root: *curl* (the tip moves radially, the inflation direction) and
*sway* (the tip moves tangentially).  Both are linear springs with critical damping, so
a neighbouring mushroom that touches a finger deflects it (tip stiffness ~50 N/m, a
soft finger).  Inflating adds a torque on the curl joint that grows with the pressure;
the fingertip force against an object is what is left of that torque after bending the
finger itself, (tau_p - k (q - q_rest)) / L, which is at most `max_tip_force` (2.5 N,
the thesis's gripper at 1 bar) when the object touches the open finger.

Drift (Fig 6.11, §6.5).  Two effects displace the fingers from where an image of an
earlier episode shows them:

* material ageing: each finger's rest shape is offset by a small random amount, drawn
  per episode ("changing their default shape under zero pressure as operation cycles
  strain the material");
* hysteresis: each fingertip lags the palm's horizontal motion through a play (backlash)
  operator of width b_i, so after a move it rests up to b_i behind, on the side opposite
  to the direction of the last motion, and stays there until the palm moves back.

Both enter as offsets of the two springs' rest angles (tip displacement / finger
length); contact displacement comes from the springs themselves.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from reap.core.io import process_temp_file

FINGER_COUNT = 3
FINGER_ANGLES = tuple(2 * math.pi * i / FINGER_COUNT for i in range(FINGER_COUNT))  # finger 0 along the palm's +x
PALM_RING_RADIUS = 0.024  # m, finger roots from the palm axis
FINGER_LENGTH = 0.060  # m, root to the end of the tip
FINGER_RADIUS = 0.006  # m, the finger is a capsule
REST_SPLAY = 0.25  # rad, open fingers lean outwards by this much
TIP_REACH = FINGER_LENGTH - FINGER_RADIUS  # root to the centre of the tip's sphere
PALM_ABOVE_TCP = TIP_REACH * math.cos(REST_SPLAY)  # the TCP: on the axis, level with the open tips
PALM_RADIUS = 0.034
PALM_THICKNESS = 0.020

# Joint (= link) indices of the multibody.
JOINT_X, JOINT_Y, JOINT_Z, JOINT_YAW = 0, 1, 2, 3
GANTRY_JOINTS = (JOINT_X, JOINT_Y, JOINT_Z, JOINT_YAW)
PALM_LINK = JOINT_YAW
CURL_JOINTS = tuple(4 + 2 * i for i in range(FINGER_COUNT))
SWAY_JOINTS = tuple(5 + 2 * i for i in range(FINGER_COUNT))
FINGER_LINKS = SWAY_JOINTS  # the capsule hangs from the sway joint


@dataclass(frozen=True)
class SoftGripperParams:
    """Mechanics of one soft finger (all three are alike) and of the pneumatic drive."""

    finger_mass: float = 0.03  # kg, a silicone finger
    curl_stiffness: float = 0.15  # N m / rad: ~50 N/m at the tip, in the bending plane
    # Across the bending plane a pneumatic finger is much stiffer.  It must be: a finger
    # squeezing a round cap with normal force N is unstable sideways (the tip slides round
    # the cap, and in a twist all three take the cap with them) unless k_sway > N L^2 / R.
    sway_stiffness: float = 1.0  # N m / rad: ~340 N/m at the tip
    max_tip_force: float = 2.5  # N at 1 bar against an object at the open position (§6.2)
    pressure_time_constant: float = 0.15  # s, first-order fill and vent of the fingers
    friction: float = 0.5  # silicone on a moist cap (pybullet multiplies it by the cap's 1.0)
    curl_limits: tuple[float, float] = (-0.6, 0.13)  # rad, inwards positive; rest is -REST_SPLAY
    sway_limits: tuple[float, float] = (-0.4, 0.4)  # rad

    @property
    def curl_torque(self) -> float:
        """Inflation torque at full pressure: the blocked tip pushes with max_tip_force."""
        return self.max_tip_force * TIP_REACH

    @property
    def finger_inertia(self) -> float:
        """A uniform rod about its root."""
        return self.finger_mass * FINGER_LENGTH**2 / 3.0

    def damping(self, stiffness: float, dt: float) -> float:
        """Critical damping, made implicit over the physics step (see `reap.sims.mushroom._stable_damping`)."""
        c = 2.0 * math.sqrt(stiffness * self.finger_inertia)
        return c / (1.0 + c * dt / self.finger_inertia)

    def tip_force(self, curl_from_rest: float, pressure: float = 1.0) -> float:
        """Static tip force against an object met after curling `curl_from_rest` rad."""
        return max(0.0, pressure * self.curl_torque - self.curl_stiffness * curl_from_rest) / TIP_REACH


@dataclass(frozen=True)
class DriftParams:
    """Ranges of the per-episode finger drift (metres at the fingertip)."""

    rest_offset_std: float = 0.0015  # ageing: Gaussian offset of each rest shape, radial and tangential
    rest_offset_max: float = 0.004
    hysteresis_range: tuple[float, float] = (0.001, 0.004)  # play width b_i, uniform


class FingerDrift:
    """Per-finger rest-shape offsets: a fixed ageing part and a play-operator (hysteresis) part.

    `update(palm_xy)` moves each finger's play state y_i so that |y_i - palm_xy| <= b_i
    (it is dragged only when the palm pulls it beyond the band), and `tip_offsets(yaw)`
    gives each tip's rest displacement in its own (radial, tangential) axes.
    """

    def __init__(self, ageing: np.ndarray, widths: np.ndarray, palm_xy: np.ndarray):
        self.ageing = np.asarray(ageing, float).reshape(FINGER_COUNT, 2)
        self.widths = np.asarray(widths, float).reshape(FINGER_COUNT)
        self.play = np.repeat(np.asarray(palm_xy, float).reshape(1, 2), FINGER_COUNT, axis=0)

    @classmethod
    def sample(cls, params: DriftParams, rng: np.random.Generator, palm_xy: np.ndarray) -> FingerDrift:
        ageing = np.clip(
            rng.normal(0.0, params.rest_offset_std, size=(FINGER_COUNT, 2)),
            -params.rest_offset_max,
            params.rest_offset_max,
        )
        widths = rng.uniform(*params.hysteresis_range, size=FINGER_COUNT)
        return cls(ageing, widths, palm_xy)

    def reset_play(self, palm_xy: np.ndarray, lag: np.ndarray | None = None) -> None:
        """Start the play states at the palm, or `lag` (world xy, per finger or shared) behind it."""
        lag = np.zeros((FINGER_COUNT, 2)) if lag is None else np.broadcast_to(np.asarray(lag, float), (FINGER_COUNT, 2))
        self.play = np.asarray(palm_xy, float)[None, :] + lag

    def update(self, palm_xy: np.ndarray) -> None:
        palm_xy = np.asarray(palm_xy, float)
        for i in range(FINGER_COUNT):
            gap = self.play[i] - palm_xy
            dist = float(np.hypot(*gap))
            if dist > self.widths[i]:
                self.play[i] = palm_xy + gap * (self.widths[i] / dist)

    def lag(self, palm_xy: np.ndarray) -> np.ndarray:
        """(3, 2) world-frame hysteresis displacement of each tip from its nominal rest."""
        return self.play - np.asarray(palm_xy, float)[None, :]

    def tip_offsets(self, palm_xy: np.ndarray, yaw: float) -> np.ndarray:
        """(3, 2) rest displacement of each tip along its (radial, tangential) axes, metres."""
        lag = self.lag(palm_xy)
        out = np.empty((FINGER_COUNT, 2))
        for i, phi in enumerate(FINGER_ANGLES):
            angle = phi + yaw
            radial = np.array([math.cos(angle), math.sin(angle)])
            tangential = np.array([-math.sin(angle), math.cos(angle)])
            out[i] = self.ageing[i] + (lag[i] @ radial, lag[i] @ tangential)
        return out


def rest_angles(tip_offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Curl and sway rest angles from tip offsets (radial outward, tangential), small angles."""
    offsets = np.asarray(tip_offsets, float)
    curl = -REST_SPLAY - offsets[:, 0] / TIP_REACH  # outward offset = less curl
    sway = offsets[:, 1] / TIP_REACH
    return curl, sway


def finger_torques(
    params: SoftGripperParams,
    pressure: float,
    curl: np.ndarray,
    curl_rate: np.ndarray,
    sway: np.ndarray,
    sway_rate: np.ndarray,
    curl_rest: np.ndarray,
    sway_rest: np.ndarray,
    dt: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Spring-damper torques of the two finger joints plus the inflation torque on curl."""
    kc, ks = params.curl_stiffness, params.sway_stiffness
    curl_torque = pressure * params.curl_torque - kc * (curl - curl_rest) - params.damping(kc, dt) * curl_rate
    sway_torque = -ks * (sway - sway_rest) - params.damping(ks, dt) * sway_rate
    return curl_torque, sway_torque


def nominal_tip_positions(yaw: float = 0.0) -> np.ndarray:
    """(3, 3) tip-sphere centres of undeflected open fingers, relative to the TCP."""
    r = PALM_RING_RADIUS + TIP_REACH * math.sin(REST_SPLAY)
    return np.array([[r * math.cos(phi + yaw), r * math.sin(phi + yaw), 0.0] for phi in FINGER_ANGLES])


def _gantry_urdf(params: SoftGripperParams) -> str:
    carriage = (
        '<inertial><mass value="0.1"/><inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial>'
    )
    tiny = (
        '<inertial><mass value="0.001"/><inertia ixx="1e-8" iyy="1e-8" izz="1e-8" ixy="0" ixz="0" iyz="0"/></inertial>'
    )
    m, length, radius = params.finger_mass, FINGER_LENGTH, FINGER_RADIUS
    i_rod = m * length**2 / 12.0
    contact = (
        f'<contact><lateral_friction value="{params.friction}"/><spinning_friction value="0.002"/>'
        f'<rolling_friction value="0.0"/></contact>'
    )
    capsule = f'<capsule radius="{radius}" length="{length - 2 * radius:.6f}"/>'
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
    for i, phi in enumerate(FINGER_ANGLES):
        x, y = PALM_RING_RADIUS * math.cos(phi), PALM_RING_RADIUS * math.sin(phi)
        links.append(f'<link name="finger{i}_hinge">{tiny}</link>')
        links.append(f"""<link name="finger{i}">{contact}
    <inertial><origin xyz="0 0 {-length / 2}"/><mass value="{m}"/>
      <inertia ixx="{i_rod:.3e}" iyy="{i_rod:.3e}" izz="{0.5 * m * radius**2:.3e}" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 {-length / 2}"/><geometry>{capsule}</geometry>
      <material name="silicone"><color rgba="0.62 0.70 0.80 1"/></material></visual>
    <collision><origin xyz="0 0 {-length / 2}"/><geometry>{capsule}</geometry></collision>
  </link>""")
        # Joint frame: x radial (outwards), y tangential.  Curl about y moves the tip to -x
        # (inwards) for positive angles; sway about x moves it along y.
        joints.append(
            f'<joint name="curl{i}" type="revolute"><parent link="palm"/><child link="finger{i}_hinge"/>'
            f'<origin xyz="{x:.6f} {y:.6f} 0" rpy="0 0 {phi:.6f}"/><axis xyz="0 1 0"/>'
            f'<limit lower="{lo_c}" upper="{hi_c}" effort="5" velocity="20"/></joint>'
        )
        joints.append(
            f'<joint name="sway{i}" type="revolute"><parent link="finger{i}_hinge"/>'
            f'<child link="finger{i}"/><origin xyz="0 0 0"/><axis xyz="1 0 0"/>'
            f'<limit lower="{lo_s}" upper="{hi_s}" effort="5" velocity="20"/></joint>'
        )
    body = "\n  ".join(links + joints)
    return f'<?xml version="1.0"?>\n<robot name="gantry_soft_gripper">\n  {body}\n</robot>\n'


@functools.lru_cache(maxsize=8)
def gantry_urdf_path(params: SoftGripperParams = SoftGripperParams()) -> str:
    """Path of the generated gantry URDF (written once per process and parameter set)."""
    text = _gantry_urdf(params)
    return process_temp_file("reap_gantry_", ".urdf", lambda path: Path(path).write_text(text))
