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
import tempfile
from dataclasses import dataclass, field

import numpy as np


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

    def scaled(self, factor: float) -> MushroomParams:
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

    The thesis's equations (8)-(10), with the axial force counted in tension only: a stem
    pushed down is carried by the casing soil beneath it and does not tear out of it, so
    pressing on a mushroom never outroots it.  Bending adds on the worst fibre.
    """
    r, length = params.stem_radius, params.stem_length
    sigma_ax = max(axial_force, 0.0) / params.area + abs(bending_force) * length * r / params.second_moment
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
    loads.sigma_axial = (
        max(loads.axial_force, 0.0) / params.area + abs(bending_force) * params.stem_length * r / params.second_moment
    )
    loads.tau_shear = abs(loads.twist_torque) * r / params.polar_moment
    loads.sigma_vm = root_stress(params, loads.axial_force, bending_force, loads.twist_torque)
    return loads


def mushroom_urdf(params: MushroomParams, rooted: bool, cap_mesh: str | None = None) -> str:
    """URDF text of the mushroom; rooted adds the anchor, spherical and prismatic joints.

    `cap_mesh` (an OBJ file of a unit cap: radius 1, height 1, base at z = 0) replaces
    the cylinder cap by that shape scaled to the cap's radius and height, for both the
    visual and the collision shape; the mass properties stay those of the cylinder.
    """
    stem_mass, cap_mass = params.stem_mass, params.cap_mass
    mass = stem_mass + cap_mass
    com_z = (stem_mass * params.stem_length / 2 + cap_mass * params.cap_centre_height) / mass
    r, R, h, length = params.stem_radius, params.cap_radius, params.cap_height, params.stem_length
    # Inertia of the two cylinders about the body's centre of mass.
    izz = 0.5 * stem_mass * r**2 + 0.5 * cap_mass * R**2
    ixx = (
        stem_mass * (3 * r**2 + length**2) / 12
        + stem_mass * (length / 2 - com_z) ** 2
        + cap_mass * (3 * R**2 + h**2) / 12
        + cap_mass * (params.cap_centre_height - com_z) ** 2
    )
    if cap_mesh is None:
        cap_z, cap_geometry = params.cap_centre_height, f'<cylinder radius="{R:.6f}" length="{h:.6f}"/>'
    else:
        cap_z, cap_geometry = length, f'<mesh filename="{cap_mesh}" scale="{R:.6f} {R:.6f} {h:.6f}"/>'
    body = f"""
  <link name="mushroom">
    <contact><lateral_friction value="{params.friction}"/><spinning_friction value="0.001"/></contact>
    <inertial><origin xyz="0 0 {com_z:.6f}"/><mass value="{mass:.6f}"/>
      <inertia ixx="{ixx:.3e}" iyy="{ixx:.3e}" izz="{izz:.3e}" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 {length / 2:.6f}"/><geometry><cylinder radius="{r:.6f}" length="{length:.6f}"/></geometry>
      <material name="stem"><color rgba="0.93 0.90 0.84 1"/></material></visual>
    <visual><origin xyz="0 0 {cap_z:.6f}"/><geometry>{cap_geometry}</geometry>
      <material name="cap"><color rgba="0.86 0.78 0.66 1"/></material></visual>
    <collision><origin xyz="0 0 {length / 2:.6f}"/><geometry><cylinder radius="{r:.6f}" length="{length:.6f}"/></geometry></collision>
    <collision><origin xyz="0 0 {cap_z:.6f}"/><geometry>{cap_geometry}</geometry></collision>
  </link>"""
    if not rooted:
        return f'<?xml version="1.0"?>\n<robot name="mushroom_free">{body}\n</robot>\n'
    tiny = (
        '<inertial><mass value="0.0001"/><inertia ixx="1e-9" iyy="1e-9" izz="1e-9" ixy="0" ixz="0" iyz="0"/></inertial>'
    )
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


# --- the rooted mushroom in a pybullet world ------------------------------------------
# Shared by every environment with a rooted mushroom: load it (rooted or free), drive its
# four root springs, and swap the rooted multibody for a free body once it outroots.

ROOTED_BODY_LINK = 1  # the mushroom's link index in the rooted multibody (anchor, root, mushroom)


def load_mushroom(
    client,
    params: MushroomParams,
    rooted: bool,
    position,
    orientation=(0, 0, 0, 1),
    *,
    soil: int | None = None,
    cap_mesh: str | None = None,
    fixed_base: bool | None = None,
) -> int:
    """Load a mushroom; a rooted one ignores `soil` and has its joints freed for the spring.

    `fixed_base` defaults to `rooted`; a free mushroom with `fixed_base=True` is a static
    body (a neighbour that does not move).
    """
    import pybullet as pb

    fixed_base = rooted if fixed_base is None else fixed_base
    with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=True) as handle:
        handle.write(mushroom_urdf(params, rooted=rooted, cap_mesh=cap_mesh))
        handle.flush()
        body = client.loadURDF(
            handle.name, basePosition=list(position), baseOrientation=list(orientation), useFixedBase=fixed_base
        )
    if rooted:
        if soil is not None:
            for link in (-1, 0, 1):
                client.setCollisionFilterPair(body, soil, link, -1, 0)
        # Free the joints from pybullet's default velocity motors; the spring acts instead.
        client.setJointMotorControl2(body, 1, pb.VELOCITY_CONTROL, force=0)
        client.setJointMotorControlMultiDof(
            body,
            0,
            pb.POSITION_CONTROL,
            targetPosition=[0, 0, 0, 1],
            targetVelocity=[0, 0, 0],
            positionGain=0,
            velocityGain=0,
            force=[0, 0, 0],
        )
    return body


def _quat_to_rotvec(quat) -> np.ndarray:
    x, y, z, w = quat
    if w < 0:
        x, y, z, w = -x, -y, -z, -w
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-12:
        return np.zeros(3)
    angle = 2.0 * math.atan2(s, w)
    return np.array([x, y, z]) / s * angle


def _stable_damping(c: float, inertia: float, dt: float) -> float:
    """Damping coefficient of a backward-Euler damper over dt: c / (1 + c dt / I).

    An explicit damper -c v overshoots (and diverges) once c dt / I > 2, which a stiff,
    light root reaches at coarse physics steps; the implicit one never does, and it is
    -c v for small steps.  The spring term stays explicit, so the elastic load (and the
    stress) is exactly k times the deflection even when a grasp holds the body still.
    """
    return c / (1.0 + c * dt / inertia)


def apply_root_spring(client, body: int, params: MushroomParams, dt: float | None = None) -> RootLoads:
    """Critically damped spring torques and force on the four root DOFs; return the loads.

    The caller compares `sigma_vm` with the yield stress and outroots the mushroom.
    With `dt` (the physics step) the dampers are implicit (`_stable_damping`), which a
    stiff, light root needs at coarse physics steps (a short thick stem at 240 Hz);
    without it every term is explicit, as in chapter 4.
    """
    import pybullet as pb

    quat, omega = client.getJointStateMultiDof(body, 0)[:2]
    stretch, stretch_rate = client.getJointState(body, 1)[:2]
    rotvec = _quat_to_rotvec(quat)
    omega = np.asarray(omega)
    bend = rotvec[:2]
    twist = rotvec[2]
    prm = params
    m = prm.mass
    i_twist = 0.5 * prm.cap_mass * prm.cap_radius**2 + 0.5 * prm.stem_mass * prm.stem_radius**2
    i_bend = m * prm.cap_centre_height**2
    # Critical damping c = 2 sqrt(k m) on each degree of freedom.
    c_bend = 2 * math.sqrt(prm.k_bend * i_bend)
    c_twist = 2 * math.sqrt(prm.k_twist * i_twist)
    c_axial = 2 * math.sqrt(prm.k_axial * m)
    if dt is not None:
        c_bend = _stable_damping(c_bend, i_bend, dt)
        c_twist = _stable_damping(c_twist, i_twist, dt)
        c_axial = _stable_damping(c_axial, m, dt)
    torque = np.empty(3)
    torque[:2] = -prm.k_bend * bend - c_bend * omega[:2]
    torque[2] = -prm.k_twist * twist - c_twist * omega[2]
    force = -prm.k_axial * stretch - c_axial * stretch_rate
    client.setJointMotorControlMultiDof(body, 0, pb.TORQUE_CONTROL, force=torque.tolist())
    client.setJointMotorControl2(body, 1, pb.TORQUE_CONTROL, force=float(force))
    return loads_from_deflection(prm, stretch, float(np.linalg.norm(bend)), float(twist))


def outroot(client, body: int, params: MushroomParams, *, cap_mesh: str | None = None) -> int:
    """Replace a rooted mushroom by a free body with the same pose and velocity; return its id."""
    state = client.getLinkState(body, ROOTED_BODY_LINK, computeLinkVelocity=1)
    com_pos, com_orn, lin, ang = state[0], state[1], state[6], state[7]
    client.removeBody(body)
    free = load_mushroom(client, params, rooted=False, position=com_pos, orientation=com_orn, cap_mesh=cap_mesh)
    # The base pose of a free body is its centre-of-mass frame, as getLinkState's [0:2].
    client.resetBasePositionAndOrientation(free, com_pos, com_orn)
    client.resetBaseVelocity(free, lin, ang)
    return free
