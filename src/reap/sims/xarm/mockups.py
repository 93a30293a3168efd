"""The five 3D-printed mushroom mock-ups of chapter 5 and their adhesive root.

Geometry.  Each mock-up is a rigid stem-and-cap body (PLA is stiff, §5.2), with its own
stem length, cap size and tilt ("different stem length, cap size and orientation",
Fig 5.2).  Mock-ups 1-4 are used for the demonstrations; mock-up 5 is held out to test
generalisation "to different mushroom heights and cap shapes", so it has the tallest
stem and the only domed (spherical) cap.  The numbers are reconstructions: the thesis
shows the mock-ups in a photograph but gives no dimensions.

Adhesive root.  The real mock-ups are stuck to the table with a putty whose amount was
chosen so that pulling straight up under the 5 N grip-force limit makes the mock-up slip
out of the fingers, while twisting first breaks the bond (§5.2, Figs 5.4-5.5).  The
putty is modelled as a rigid-plastic bond on four joints at the stem base (twist about
the vertical, two bending axes, vertical pull-off), each resisting with a bounded force:

* twist: yields at `twist_yield_torque` (well below the torque two fingers at 5 N can
  pass on by friction), so a twisting grasp turns the mock-up; the largest twist
  reached is the bond's damage d = min(1, |theta|max / twist_break_angle);
* pull: holds up to `pull_strength * (1 - d)`.  Undamaged, that is 2.5x what two
  fingers at 5 N with friction 0.8 can carry (8 N), so lifting alone slips; after a
  full twist (d = 1) the bond is broken and the mock-up comes away;
* bending: yields at `bend_yield_torque`, so the small rocking that twisting an
  off-axis cap causes does not tear the cap out of the fingers.

When the bond breaks (d reaches 1, or the stem has been pulled `pull_break_stretch` off
the table) the rooted body is replaced by a free one with the same pose and velocity.

Twist and bending are velocity servos with a force limit (yielding is what they are for);
the pull joint is a position servo with a force limit, because a velocity servo creeps
under a sustained pull when pybullet's iterative solver does not fully converge against
the arm's stiff grasp (at 60 solver iterations it crept off the table at 7 N of 20 N).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

FINGER_FRICTION = 1.0  # the finger pads (see reap.sims.xarm.robot)


@dataclass(frozen=True)
class MockupGeometry:
    """One mock-up: lengths in metres, tilt in radians (of the stem from the vertical)."""

    name: str
    stem_length: float
    stem_radius: float
    cap_radius: float
    cap_height: float  # a "dome" cap is a sphere: cap_height == 2 * cap_radius
    cap_shape: str  # "disc" (cylinder) | "dome" (sphere)
    tilt: float
    density: float = 400.0  # kg/m^3: PLA (1,240) printed at ~30 % infill
    friction: float = 0.8  # PLA; pybullet multiplies it by the finger's 1.0

    def __post_init__(self) -> None:
        if self.cap_shape not in ("disc", "dome"):
            raise ValueError(f"cap_shape must be 'disc' or 'dome', got {self.cap_shape!r}")

    # --- shape along the stem axis (body frame: origin at the stem base, z up the stem) ---
    @property
    def cap_centre_s(self) -> float:
        """Distance along the stem axis from the stem base to the cap's centre."""
        if self.cap_shape == "dome":
            # The stem enters the sphere by a third of its radius.
            return self.stem_length + self.cap_radius * (2.0 / 3.0)
        return self.stem_length + self.cap_height / 2.0

    @property
    def stem_mass(self) -> float:
        return self.density * math.pi * self.stem_radius**2 * self.stem_length

    @property
    def cap_mass(self) -> float:
        if self.cap_shape == "dome":
            return self.density * 4.0 / 3.0 * math.pi * self.cap_radius**3
        return self.density * math.pi * self.cap_radius**2 * self.cap_height

    @property
    def mass(self) -> float:
        return self.stem_mass + self.cap_mass

    @property
    def com_s(self) -> float:
        """Centre of mass along the stem axis."""
        return (self.stem_mass * self.stem_length / 2 + self.cap_mass * self.cap_centre_s) / self.mass

    def inertia(self) -> tuple[float, float]:
        """(I about a diameter through the COM, I about the stem axis), kg m^2."""
        ms, mc, r, length, R = self.stem_mass, self.cap_mass, self.stem_radius, self.stem_length, self.cap_radius
        axial = 0.5 * ms * r**2 + (0.4 if self.cap_shape == "dome" else 0.5) * mc * R**2
        if self.cap_shape == "dome":
            cap_diam = 0.4 * mc * R**2
        else:
            cap_diam = mc * (3 * R**2 + self.cap_height**2) / 12
        diam = (
            ms * (3 * r**2 + length**2) / 12
            + ms * (length / 2 - self.com_s) ** 2
            + cap_diam
            + mc * (self.cap_centre_s - self.com_s) ** 2
        )
        return diam, axial

    # --- in the mock-up's own frame (the layout turns it about the vertical) -----------
    def cap_centre_local(self) -> np.ndarray:
        """Cap centre in the mock-up frame (origin at the stem base, x = tilt direction)."""
        s = self.cap_centre_s
        return np.array([s * math.sin(self.tilt), 0.0, s * math.cos(self.tilt)])


@dataclass(frozen=True)
class AdhesiveBond:
    """The putty root (see module docstring).  Forces in N, torques in N m, angles in rad."""

    twist_yield_torque: float = 0.03
    twist_break_angle: float = math.radians(30.0)
    pull_strength: float = 20.0
    pull_break_stretch: float = 0.003
    bend_yield_torque: float = 0.05

    def damage(self, max_twist: float) -> float:
        return min(1.0, abs(max_twist) / self.twist_break_angle)

    def pull_hold(self, damage: float) -> float:
        """Largest upward pull the bond resists at this damage."""
        return self.pull_strength * (1.0 - damage)


def grip_pull_capacity(grip_force: float, geometry: MockupGeometry, finger_friction: float = FINGER_FRICTION) -> float:
    """Vertical pull two fingers squeezing with `grip_force` each can pass on by friction."""
    return 2.0 * grip_force * geometry.friction * finger_friction


def grip_twist_capacity(grip_force: float, geometry: MockupGeometry, finger_friction: float = FINGER_FRICTION) -> float:
    """Torque about the vertical the same grasp passes on (contacts at the cap's rim)."""
    return grip_pull_capacity(grip_force, geometry, finger_friction) * geometry.cap_radius


MOCKUPS: dict[int, MockupGeometry] = {
    1: MockupGeometry("short stem, medium disc cap", 0.030, 0.009, 0.022, 0.018, "disc", math.radians(8.0)),
    2: MockupGeometry("long stem, wide disc cap", 0.040, 0.010, 0.027, 0.016, "disc", math.radians(12.0)),
    3: MockupGeometry("shortest stem, small tall cap", 0.024, 0.008, 0.019, 0.022, "disc", math.radians(16.0)),
    4: MockupGeometry("medium stem, flat wide cap", 0.035, 0.009, 0.025, 0.012, "disc", math.radians(20.0)),
    5: MockupGeometry("tallest stem, domed cap", 0.050, 0.009, 0.021, 0.042, "dome", math.radians(14.0)),
}
TRAIN_MOCKUPS: tuple[int, ...] = (1, 2, 3, 4)
HELD_OUT_MOCKUP = 5

STEM_RGBA = "0.90 0.88 0.82 1"
CAP_RGBA = "0.94 0.91 0.84 1"


def _tilted(geometry: MockupGeometry, s: float) -> tuple[float, float, float]:
    """A point s along the tilted stem axis, in the mock-up frame."""
    return (s * math.sin(geometry.tilt), 0.0, s * math.cos(geometry.tilt))


def _mockup_link(geometry: MockupGeometry) -> str:
    g = geometry
    rpy = f"0 {g.tilt:.6f} 0"
    stem = _tilted(g, g.stem_length / 2)
    cap = _tilted(g, g.cap_centre_s)
    com = _tilted(g, g.com_s)
    if g.cap_shape == "dome":
        cap_geom = f'<sphere radius="{g.cap_radius:.6f}"/>'
    else:
        cap_geom = f'<cylinder radius="{g.cap_radius:.6f}" length="{g.cap_height:.6f}"/>'
    stem_geom = f'<cylinder radius="{g.stem_radius:.6f}" length="{g.stem_length:.6f}"/>'
    diam, axial = g.inertia()

    def xyz(p):
        return " ".join(f"{v:.6f}" for v in p)

    return f"""
  <link name="mockup">
    <contact><lateral_friction value="{g.friction}"/><spinning_friction value="0.002"/></contact>
    <inertial><origin xyz="{xyz(com)}" rpy="{rpy}"/><mass value="{g.mass:.6f}"/>
      <inertia ixx="{diam:.3e}" iyy="{diam:.3e}" izz="{axial:.3e}" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="{xyz(stem)}" rpy="{rpy}"/><geometry>{stem_geom}</geometry>
      <material name="stem"><color rgba="{STEM_RGBA}"/></material></visual>
    <visual><origin xyz="{xyz(cap)}" rpy="{rpy}"/><geometry>{cap_geom}</geometry>
      <material name="cap"><color rgba="{CAP_RGBA}"/></material></visual>
    <collision><origin xyz="{xyz(stem)}" rpy="{rpy}"/><geometry>{stem_geom}</geometry></collision>
    <collision><origin xyz="{xyz(cap)}" rpy="{rpy}"/><geometry>{cap_geom}</geometry></collision>
  </link>"""


# Joints of the rooted mock-up, in pybullet's joint order.
BOND_TWIST, BOND_BEND_X, BOND_BEND_Y, BOND_PULL = 0, 1, 2, 3
MOCKUP_LINK = 3  # the body's link index in the rooted multibody


def mockup_urdf(geometry: MockupGeometry, rooted: bool) -> str:
    """URDF text of a mock-up; rooted puts it on the four bond joints at its stem base."""
    body = _mockup_link(geometry)
    if not rooted:
        return f'<?xml version="1.0"?>\n<robot name="mockup_free">{body}\n</robot>\n'
    tiny = (
        '<inertial><mass value="0.001"/><inertia ixx="1e-8" iyy="1e-8" izz="1e-8" ixy="0" ixz="0" iyz="0"/></inertial>'
    )
    bend = math.radians(15.0)
    return f"""<?xml version="1.0"?>
<robot name="mockup_rooted">
  <link name="anchor">{tiny}</link>
  <link name="twist">{tiny}</link>
  <link name="bend_x">{tiny}</link>
  <link name="bend_y">{tiny}</link>{body}
  <joint name="bond_twist" type="continuous">
    <parent link="anchor"/><child link="twist"/><origin xyz="0 0 0"/><axis xyz="0 0 1"/>
  </joint>
  <joint name="bond_bend_x" type="revolute">
    <parent link="twist"/><child link="bend_x"/><origin xyz="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="{-bend}" upper="{bend}" effort="10" velocity="10"/>
  </joint>
  <joint name="bond_bend_y" type="revolute">
    <parent link="bend_x"/><child link="bend_y"/><origin xyz="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="{-bend}" upper="{bend}" effort="10" velocity="10"/>
  </joint>
  <joint name="bond_pull" type="prismatic">
    <parent link="bend_y"/><child link="mockup"/><origin xyz="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="0.02" effort="1000" velocity="10"/>
  </joint>
</robot>
"""
