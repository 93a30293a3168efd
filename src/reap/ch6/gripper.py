"""The chapter-6 gantry and its soft three-finger gripper, as one pybullet multibody.

Gantry.  The real robot (§6.2) moves along the shelf (x, wheels M1), across it (y,
slide M2) and down to the bed (z, slide M3); of the gripper's own motors only the
twist (M6) is used.  Here these are four position-servoed joints: prismatic x, y, z
and a revolute yaw, in that order.  The z joint's zero is the tool point (TCP) on the
soil, so its reading is the "encoder measurement of the z-coordinate" the models get.

Gripper.  Three silicone fingers hang from the palm at 120 degrees.  A real pneumatic
finger has no joints and no proprioception; it bends along its whole length.  Here each
finger is a chain of `FINGER_SEGMENTS` capsules: at the root a *curl* joint (the tip
moves radially, the inflation direction) and a *sway* joint (the tip moves
tangentially), and between segments a *bend* joint parallel to curl.  Curl and bend
joints are the discretised bending beam: each is a linear spring of stiffness
N k_c (N segments; k_c is the finger's stiffness against a uniform bending moment), so
a tip load bends the distal segments more than the root, as in a cantilever (tip
stiffness ~100 N/m, a soft finger).  Inflating applies the same moment at every one of
them, because a pneumatic bending actuator's moment is uniform along its length: a free
finger curls into an arc, and a finger whose middle meets an object keeps wrapping
with its distal part.  The fingertip force against an object met by the tip of the
open finger is at most `max_tip_force` (2.5 N, the thesis's gripper at 1 bar).  Every
joint is critically damped.

Why the segments matter (the grasp envelope, `reap.ch6.envelope`).  A rigid straight
finger pivoting at the palm is a column: it meets a cap with its shaft wherever its tip
is, holds any load its tip hooks under the rim, and presses its tip into the casing
soil with whatever force the z slide has.  A bending finger does none of that: pushed
down on the soil it buckles, and a cap hooked only under its distal segment bends that
segment open and slips out.

Drift (Fig 6.11, §6.5).  Two effects displace the fingers from where an image of an
earlier episode shows them:

* material ageing: each finger's rest shape is offset by a small random amount, drawn
  per episode ("changing their default shape under zero pressure as operation cycles
  strain the material");
* hysteresis: each fingertip lags the palm's horizontal motion through a play (backlash)
  operator of width b_i, so after a move it rests up to b_i behind, on the side opposite
  to the direction of the last motion, and stays there until the palm moves back.

Both enter as offsets of the root joints' rest angles (tip displacement / finger
length; the open finger is straight, so a root rotation moves the tip rigidly); contact
displacement comes from the springs themselves.

This module is the mechanics: the geometry, the joint indices, the springs, dampers and
drift the environment applies each step.  The multibody pybullet loads is written from
them by ``reap.ch6.gantry_urdf``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

FINGER_COUNT = 3
FINGER_ANGLES = tuple(2 * math.pi * i / FINGER_COUNT for i in range(FINGER_COUNT))  # finger 0 along the palm's +x
PALM_RING_RADIUS = 0.024  # m, finger roots from the palm axis
FINGER_LENGTH = 0.060  # m, root to the end of the tip
FINGER_RADIUS = 0.006  # m, the finger is a chain of capsules of this radius
FINGER_SEGMENTS = 3  # capsules per finger: the bending beam's discretisation
REST_SPLAY = 0.25  # rad, open fingers lean outwards by this much
TIP_REACH = FINGER_LENGTH - FINGER_RADIUS  # root to the centre of the tip's sphere
SEGMENT_SPACING = TIP_REACH / FINGER_SEGMENTS  # joint to joint; the capsules' sphere centres sit on the joints
PALM_ABOVE_TCP = TIP_REACH * math.cos(REST_SPLAY)  # the TCP: on the axis, level with the open tips
PALM_RADIUS = 0.034
PALM_THICKNESS = 0.020

# Joint (= link) indices of the multibody: the gantry, then per finger the root curl
# (into a massless hinge link), the sway (into segment 0) and one bend per further segment.
JOINT_X, JOINT_Y, JOINT_Z, JOINT_YAW = 0, 1, 2, 3
GANTRY_JOINTS = (JOINT_X, JOINT_Y, JOINT_Z, JOINT_YAW)
PALM_LINK = JOINT_YAW
_JOINTS_PER_FINGER = FINGER_SEGMENTS + 1
_FINGER_BASE = tuple(4 + _JOINTS_PER_FINGER * i for i in range(FINGER_COUNT))
CURL_JOINTS = _FINGER_BASE
SWAY_JOINTS = tuple(b + 1 for b in _FINGER_BASE)
BEND_JOINTS = tuple(tuple(b + 1 + j for j in range(1, FINGER_SEGMENTS)) for b in _FINGER_BASE)
# Every joint bent by inflation, per finger: root curl first, then the bends towards the tip.
BENDING_JOINTS = tuple((c, *bends) for c, bends in zip(CURL_JOINTS, BEND_JOINTS))
FINGER_SEGMENT_LINKS = tuple(tuple(b + 1 + j for j in range(FINGER_SEGMENTS)) for b in _FINGER_BASE)
TIP_LINKS = tuple(links[-1] for links in FINGER_SEGMENT_LINKS)


@dataclass(frozen=True)
class SoftGripperParams:
    """Mechanics of one soft finger (all three are alike) and of the pneumatic drive."""

    finger_mass: float = 0.03  # kg, a silicone finger
    # Rotor-like inertia added to every segment about its bending axes (MuJoCo's joint
    # armature).  It keeps the explicit joint springs stable at the physics rate: the
    # chain's fastest mode (neighbouring joints bending against each other) would
    # otherwise have omega dt > 2 at 480 Hz.  It slows only that mode (to ~30 Hz), far
    # faster than the fingers' 0.15 s fill.
    armature: float = 1.0e-5  # kg m^2
    # Against a uniform bending moment (inflation): the tip turns 1 rad per 0.15 N m.
    # Each of the N bending joints is N times stiffer (see `segment_stiffness`).
    curl_stiffness: float = 0.15  # N m / rad
    # Across the bending plane a pneumatic finger is much stiffer.  It must be: a finger
    # squeezing a round cap with normal force N is unstable sideways (the tip slides round
    # the cap, and in a twist all three take the cap with them) unless k_sway > N L^2 / R.
    sway_stiffness: float = 1.0  # N m / rad: ~340 N/m at the tip
    max_tip_force: float = 2.5  # N at 1 bar against an object at the open position (§6.2)
    pressure_time_constant: float = 0.15  # s, first-order fill and vent of the fingers
    friction: float = 0.5  # silicone on a moist cap (pybullet multiplies it by the cap's 1.0)
    curl_limits: tuple[float, float] = (-0.6, 0.13)  # rad, inwards positive; rest is -REST_SPLAY
    bend_limits: tuple[float, float] = (-0.35, 0.6)  # rad per bend joint, inwards positive; rest is 0
    sway_limits: tuple[float, float] = (-0.4, 0.4)  # rad

    @property
    def curl_torque(self) -> float:
        """Inflation torque at full pressure: the blocked tip pushes with max_tip_force."""
        return self.max_tip_force * TIP_REACH

    @property
    def segment_stiffness(self) -> float:
        """Spring of each curl and bend joint: N of them in series give `curl_stiffness`."""
        return FINGER_SEGMENTS * self.curl_stiffness

    def tip_stiffness(self) -> float:
        """Static stiffness (N/m) of the straight finger's tip against a force across it."""
        arms = TIP_REACH * (1.0 - np.arange(FINGER_SEGMENTS) / FINGER_SEGMENTS)
        return 1.0 / float(np.sum(arms**2) / self.segment_stiffness)

    def bending_mass_matrix(self) -> np.ndarray:
        """(N, N) mass matrix of the straight finger's bending joints (segments as rods, plus armature)."""
        m = self.finger_mass / FINGER_SEGMENTS
        own = segment_inertia(self)[0]  # about the bending axis
        centres = SEGMENT_SPACING * (np.arange(FINGER_SEGMENTS) + 0.5)  # from the root
        joints = SEGMENT_SPACING * np.arange(FINGER_SEGMENTS)
        out = np.zeros((FINGER_SEGMENTS, FINGER_SEGMENTS))
        for i in range(FINGER_SEGMENTS):
            for j in range(FINGER_SEGMENTS):
                for k in range(max(i, j), FINGER_SEGMENTS):
                    out[i, j] += m * (centres[k] - joints[i]) * (centres[k] - joints[j]) + own
        return out

    def joint_inertias(self) -> np.ndarray:
        """(N,) inertia each bending joint feels with the others free: 1 / (M^-1)_jj.

        This, not the inertia of the finger beyond the joint, is what limits an explicit
        damper: the chain's fastest mode has neighbouring joints moving against each other.
        """
        return 1.0 / np.diag(np.linalg.inv(self.bending_mass_matrix()))

    def damping(self, stiffness: float, inertia: np.ndarray | float, dt: float) -> np.ndarray:
        """Critical damping, made implicit over the physics step (see `reap.sims.mushroom._stable_damping`)."""
        inertia = np.asarray(inertia, float)
        c = 2.0 * np.sqrt(stiffness * inertia)
        return c / (1.0 + c * dt / inertia)

    def tip_force(self, curl_from_rest: float, pressure: float = 1.0) -> float:
        """Static tip force against an object met by the tip after the root curled `curl_from_rest` rad.

        The root joint's balance: what is left of the inflation moment after bending
        its own spring, over the tip's lever arm.
        """
        return max(0.0, pressure * self.curl_torque - self.segment_stiffness * curl_from_rest) / TIP_REACH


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


@functools.lru_cache(maxsize=16)
def _joint_damping(params: SoftGripperParams, dt: float) -> tuple[np.ndarray, float]:
    """(N,) damping of the bending joints and that of the sway joint (per physics step, cached)."""
    inertias = params.joint_inertias()
    return params.damping(params.segment_stiffness, inertias, dt), float(
        params.damping(params.sway_stiffness, inertias[0], dt)
    )


def finger_torques(
    params: SoftGripperParams,
    pressure: float,
    bending: np.ndarray,
    bending_rate: np.ndarray,
    sway: np.ndarray,
    sway_rate: np.ndarray,
    curl_rest: np.ndarray,
    sway_rest: np.ndarray,
    dt: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Spring-damper torques of the finger joints plus the inflation moment on every bending joint.

    `bending` is (3, N): per finger the root curl then the bends; only the root's rest
    angle drifts (`curl_rest`), the bends rest straight.
    """
    kb, ks = params.segment_stiffness, params.sway_stiffness
    rest = np.zeros_like(np.asarray(bending, float))
    rest[:, 0] = curl_rest
    bend_damping, sway_damping = _joint_damping(params, dt)
    bend_torque = pressure * params.curl_torque - kb * (bending - rest) - bend_damping[None, :] * bending_rate
    sway_torque = -ks * (sway - sway_rest) - sway_damping * sway_rate
    return bend_torque, sway_torque


def nominal_tip_positions(yaw: float = 0.0) -> np.ndarray:
    """(3, 3) tip-sphere centres of undeflected open fingers, relative to the TCP."""
    r = PALM_RING_RADIUS + TIP_REACH * math.sin(REST_SPLAY)
    return np.array([[r * math.cos(phi + yaw), r * math.sin(phi + yaw), 0.0] for phi in FINGER_ANGLES])


def segment_inertia(params: SoftGripperParams) -> tuple[float, float, float]:
    """Principal inertia of one finger segment: a rod across its bending axes, plus the armature."""
    m = params.finger_mass / FINGER_SEGMENTS
    across = m * (SEGMENT_SPACING + 2 * FINGER_RADIUS) ** 2 / 12.0 + params.armature
    return across, across, 0.5 * m * FINGER_RADIUS**2
