"""The mushroom: a stem-and-cap rigid body rooted by a 4-DOF spring (thesis §4.2).

The root is a spherical joint (two bending axes and the twist axis) followed by a
prismatic joint along the stem (axial stretch).  Stiffness follows a solid cylinder of
linear isotropic material:

    K_ax = E A / l,   K_rot = G J / l,   K_bend = 3 E I / l,   G = E / (2 (1 + nu))

with A = pi r^2, I = pi r^4 / 4, J = pi r^4 / 2.  Each degree of freedom also gets a
critically damped term.  The stress in the stem under axial force p, bending moment
M = f l and twisting torque tau is

    sigma_ax = p / A + f l r / I,   tau_zx = tau r / J,   sigma_VM = sqrt(sigma_ax^2 + 3 tau_zx^2)

and the mushroom outroots once sigma_VM > S_y.

Yield stress.  Table 4.1 prints "14,000 kPa" (14 MPa).  With a 15 mm stem that would
take ~2.5 kN of pull, while the thesis describes a mushroom that slips out of a 1 N
grip when pulled and outroots when twisted first.  14,000 *Pa* (14 kPa) gives exactly
that: ~2.5 N of pure pull (more than two fingers at 1 N and friction 1 can hold) or a
twist of ~50 degrees at nominal E, nu.  reap therefore uses S_y = 14 kPa; the value is a
config parameter and the choice is tested in tests/test_env_physics.py.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass(frozen=True)
class MushroomParams:
    """Geometry (metres), material (pascals) and mass of one mushroom."""

    stem_radius: float = 0.0075
    stem_length: float = 0.030
    cap_radius: float = 0.020
    cap_height: float = 0.016
    density: float = 600.0  # kg/m^3; fresh Agaricus is lighter than water
    youngs_modulus: float = 0.10e6  # Table 4.1: 0.05-0.15 MPa
    poisson_ratio: float = 0.4  # Table 4.1: 0.3-0.5
    yield_stress: float = 14.0e3  # see module docstring: 14 kPa, not 14 MPa
    friction: float = 1.0  # lateral friction of the cap surface

    def scaled(self, factor: float) -> "MushroomParams":
        """The same mushroom, every length multiplied by `factor` (size randomisation)."""
        return MushroomParams(
            stem_radius=self.stem_radius * factor,
            stem_length=self.stem_length * factor,
            cap_radius=self.cap_radius * factor,
            cap_height=self.cap_height * factor,
            density=self.density,
            youngs_modulus=self.youngs_modulus,
            poisson_ratio=self.poisson_ratio,
            yield_stress=self.yield_stress,
            friction=self.friction,
        )

    # --- section properties of the solid cylindrical stem -------------------------
    @property
    def area(self) -> float:
        return math.pi * self.stem_radius**2

    @property
    def second_moment(self) -> float:
        """I, second moment of area about a diameter."""
        return math.pi * self.stem_radius**4 / 4.0

    @property
    def polar_moment(self) -> float:
        """J, second polar moment of area."""
        return math.pi * self.stem_radius**4 / 2.0

    @property
    def shear_modulus(self) -> float:
        return self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))

    # --- stiffness of the four root degrees of freedom ---------------------------
    @property
    def k_axial(self) -> float:
        return self.youngs_modulus * self.area / self.stem_length

    @property
    def k_twist(self) -> float:
        return self.shear_modulus * self.polar_moment / self.stem_length

    @property
    def k_bend(self) -> float:
        return 3.0 * self.youngs_modulus * self.second_moment / self.stem_length

    # --- mass properties ----------------------------------------------------------
    @property
    def stem_mass(self) -> float:
        return self.density * self.area * self.stem_length

    @property
    def cap_mass(self) -> float:
        return self.density * math.pi * self.cap_radius**2 * self.cap_height

    @property
    def mass(self) -> float:
        return self.stem_mass + self.cap_mass

    @property
    def cap_centre_height(self) -> float:
        return self.stem_length + self.cap_height / 2.0

    @property
    def top_height(self) -> float:
        return self.stem_length + self.cap_height


@dataclass
class RootLoads:
    """Elastic loads carried by the root at one instant, and the stresses they cause."""

    axial_force: float  # p, newtons (tension positive)
    bending_moment: float  # f * l, newton-metres
    twist_torque: float  # tau, newton-metres
    sigma_axial: float = field(init=False)
    tau_shear: float = field(init=False)
    sigma_vm: float = field(init=False)


def root_stress(params: MushroomParams, axial_force: float, bending_force: float, twist_torque: float) -> float:
    """Von Mises stress (Pa) of the stem under axial force p, bending force f and torque tau.

    Direct transcription of the thesis's equations (8)-(10); compression and tension are
    treated alike, as the worst fibre of the section.
    """
    r, length = params.stem_radius, params.stem_length
    sigma_ax = abs(axial_force) / params.area + abs(bending_force) * length * r / params.second_moment
    tau_zx = abs(twist_torque) * r / params.polar_moment
    return math.sqrt(sigma_ax**2 + 3.0 * tau_zx**2)


def loads_from_deflection(params: MushroomParams, stretch: float, bend_angle: float, twist_angle: float) -> RootLoads:
    """Elastic loads for a root deflected by (stretch, bend angle, twist angle)."""
    loads = RootLoads(
        axial_force=params.k_axial * stretch,
        bending_moment=params.k_bend * bend_angle,
        twist_torque=params.k_twist * twist_angle,
    )
    bending_force = loads.bending_moment / params.stem_length
    r = params.stem_radius
    loads.sigma_axial = abs(loads.axial_force) / params.area + abs(bending_force) * params.stem_length * r / params.second_moment
    loads.tau_shear = abs(loads.twist_torque) * r / params.polar_moment
    loads.sigma_vm = root_stress(params, loads.axial_force, bending_force, loads.twist_torque)
    return loads


def mushroom_urdf(params: MushroomParams, rooted: bool) -> str:
    """URDF text of the mushroom; rooted adds the anchor, spherical and prismatic joints."""
    stem_mass, cap_mass = params.stem_mass, params.cap_mass
    mass = stem_mass + cap_mass
    com_z = (stem_mass * params.stem_length / 2 + cap_mass * params.cap_centre_height) / mass
    r, R, h, length = params.stem_radius, params.cap_radius, params.cap_height, params.stem_length
    # Inertia of the two cylinders about the body's centre of mass.
    izz = 0.5 * stem_mass * r**2 + 0.5 * cap_mass * R**2
    ixx = (
        stem_mass * (3 * r**2 + length**2) / 12 + stem_mass * (length / 2 - com_z) ** 2
        + cap_mass * (3 * R**2 + h**2) / 12 + cap_mass * (params.cap_centre_height - com_z) ** 2
    )
    body = f"""
  <link name="mushroom">
    <contact><lateral_friction value="{params.friction}"/><spinning_friction value="0.001"/></contact>
    <inertial><origin xyz="0 0 {com_z:.6f}"/><mass value="{mass:.6f}"/>
      <inertia ixx="{ixx:.3e}" iyy="{ixx:.3e}" izz="{izz:.3e}" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 {length / 2:.6f}"/><geometry><cylinder radius="{r:.6f}" length="{length:.6f}"/></geometry>
      <material name="stem"><color rgba="0.93 0.90 0.84 1"/></material></visual>
    <visual><origin xyz="0 0 {params.cap_centre_height:.6f}"/><geometry><cylinder radius="{R:.6f}" length="{h:.6f}"/></geometry>
      <material name="cap"><color rgba="0.86 0.78 0.66 1"/></material></visual>
    <collision><origin xyz="0 0 {length / 2:.6f}"/><geometry><cylinder radius="{r:.6f}" length="{length:.6f}"/></geometry></collision>
    <collision><origin xyz="0 0 {params.cap_centre_height:.6f}"/><geometry><cylinder radius="{R:.6f}" length="{h:.6f}"/></geometry></collision>
  </link>"""
    if not rooted:
        return f'<?xml version="1.0"?>\n<robot name="mushroom_free">{body}\n</robot>\n'
    tiny = '<inertial><mass value="0.0001"/><inertia ixx="1e-9" iyy="1e-9" izz="1e-9" ixy="0" ixz="0" iyz="0"/></inertial>'
    return f"""<?xml version="1.0"?>
<robot name="mushroom_rooted">
  <link name="anchor">{tiny}</link>
  <link name="root">{tiny}</link>{body}
  <joint name="root_spherical" type="spherical">
    <parent link="anchor"/><child link="root"/><origin xyz="0 0 0"/><axis xyz="0 0 1"/>
  </joint>
  <joint name="root_axial" type="prismatic">
    <parent link="root"/><child link="mushroom"/><origin xyz="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-0.02" upper="0.05" effort="1000" velocity="10"/>
  </joint>
</robot>
"""
