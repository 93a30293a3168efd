"""XArmPick: the chapter-5 picking task, a simulated analogue of the real xArm6 set-up.

An xArm6 with a force-limited two-finger gripper (see `reap.sims.xarm.robot`) picks one of five
mushroom mock-ups stuck to the table by an adhesive root (see `mockups`): under the 5 N
grip-force limit, lifting alone makes the mock-up slip out of the fingers, while
twisting first breaks the bond.  Success, as in §5.4: the gripper above 260 mm from
the table, holding the mock-up, within 30 s.

Action (5-D, §5.1): task-space velocities of the gripper v_x, v_y, v_z (m/s, of the TCP),
omega_yaw (rad/s) and the close trigger, a continuous value the env thresholds
(closed when > `close_threshold`, 0.5).  Roll and pitch are held at zero: the gripper
always points straight down.  v_x and v_y are in the gripper's own frame (its commanded
yaw; `gripper_to_world`), v_z is vertical: the eye-in-hand camera turns with the gripper,
so an offset in the image asks for the same action whatever the gripper's yaw, which a
world-frame label would not (the same picture would carry labels rotated by the yaw).

Control rate.  An action is held for 1/control_hz seconds.  The physics runs at
`sim_hz`; step i covers the physics steps round(i*sim_hz/f) .. round((i+1)*sim_hz/f),
so any control rate works, and the commanded TCP pose is integrated at every physics
step.  Holding the mean (duration-weighted) of k consecutive actions for their total
duration therefore moves the commanded pose exactly as those k actions did: this is
what lets 30 Hz recordings be sub-sampled into 3 Hz trajectories honestly (see
chapter 5's data).  Policies are rolled out at 3 Hz, as in the thesis.

Observation: `rgb` (56x84x3 uint8) from the eye-in-hand camera above the end-effector,
plus proprioception the real robot reports: `ee_pos` (TCP, m), `ee_yaw` (rad) and
`grip` (pad opening, 1 = open, 0 = shut).

Randomisation per episode, as in §5.3: the gripper starts at a fixed height, at a random
position in a 120 mm square centred on the mock-up, and the mock-up has a random yaw.
The light (direction and strength) also changes between episodes, because the thesis
"intentionally did not strictly dictate" the lighting.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
import pybullet as pb
from pybullet_utils import bullet_client

from reap.sims.pose import quat_yaw
from reap.sims.soil import soil_texture_path
from reap.sims.xarm import robot
from reap.sims.xarm.bonded import BondedMockup
from reap.sims.xarm.mockups import MOCKUPS, AdhesiveBond, MockupGeometry

IMAGE_HEIGHT, IMAGE_WIDTH = 56, 84
ACTION_DIM = 5
IK_ITERATIONS = 10  # warm-started from the current joints; sub-millimetre tracking


def wrap_angle(angle: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


def hold_physics_steps(step_index: int, sim_hz: int, control_hz: float) -> int:
    """Physics steps for which control step `step_index` holds its action.

    Step i spans round(i r) .. round((i+1) r) with r = sim_hz / control_hz, so k steps
    at k times a rate always add up to exactly one step at that rate when r k is whole
    (30, 33, 36 and 39 Hz against 3 Hz at 240 Hz physics: 80 physics steps).
    """
    ratio = sim_hz / control_hz
    return int(round((step_index + 1) * ratio)) - int(round(step_index * ratio))


def gripper_to_world(velocity, yaw: float) -> np.ndarray:
    """(v_x, v_y[, ...]) in the gripper frame at `yaw` -> the same in the world frame.

    Only the first two components turn (about the vertical); the rest pass through.
    """
    v = np.array(velocity, np.float64)
    c, s = math.cos(yaw), math.sin(yaw)
    v[0], v[1] = c * v[0] - s * v[1], s * v[0] + c * v[1]
    return v


def world_to_gripper(velocity, yaw: float) -> np.ndarray:
    """Inverse of `gripper_to_world`."""
    return gripper_to_world(velocity, -yaw)


def down_quat(yaw: float) -> tuple:
    """Orientation of a gripper pointing straight down, turned by `yaw` about the vertical."""
    return pb.getQuaternionFromEuler([math.pi, 0.0, yaw])


@dataclass(frozen=True)
class CameraConfig:
    """The eye-in-hand camera, in the gripper frame (z along the fingers, y the closing axis)."""

    # At the flange ("mounted above the end-effector"), beside the gripper body and off
    # the closing axis, far enough out that the body hides neither the pads nor the cap
    # between them, tilted so that the pads sit in the lower part of the image.
    offset_x: float = 0.09
    offset_z: float = 0.0
    pitch: float = math.radians(15.0)
    fov_deg: float = 46.0  # vertical; 84/56 aspect gives ~64 deg across (D435 colour: 69 x 42)
    near: float = 0.02
    far: float = 1.0


@dataclass(frozen=True)
class LightConfig:
    """Range of the per-episode light (tiny renderer's directional light)."""

    elevation_deg: tuple[float, float] = (45.0, 85.0)
    ambient: tuple[float, float] = (0.45, 0.70)
    diffuse: tuple[float, float] = (0.30, 0.55)
    colour_jitter: float = 0.06  # per channel, around white

    def sample(self, rng: np.random.Generator, random: bool = True) -> tuple[tuple, tuple, float, float]:
        """(direction, colour, ambient, diffuse) of one episode's light.

        The five draws happen even when ``random`` is false (a fixed, mid-range light), so
        everything drawn after the light is the same either way.
        """
        azimuth = rng.uniform(-math.pi, math.pi)
        elevation = math.radians(rng.uniform(*self.elevation_deg))
        colour = 1.0 + rng.uniform(-self.colour_jitter, self.colour_jitter, size=3)
        ambient = rng.uniform(*self.ambient)
        diffuse = rng.uniform(*self.diffuse)
        if not random:
            azimuth, elevation, colour = 0.6, math.radians(70.0), np.ones(3)
            ambient, diffuse = float(np.mean(self.ambient)), float(np.mean(self.diffuse))
        direction = (
            math.cos(elevation) * math.cos(azimuth),
            math.cos(elevation) * math.sin(azimuth),
            math.sin(elevation),
        )
        return direction, tuple(float(c) for c in colour), float(ambient), float(diffuse)


@dataclass(frozen=True)
class XArmPickConfig:
    sim_hz: int = 240
    control_hz: float = 3.0  # the thesis's policy rate; demonstrations are recorded at ~30 Hz
    max_seconds: float = 30.0  # §5.4: success within 30 s
    grip_force_limit: float = 5.0  # N, §5.2
    close_threshold: float = 0.5
    max_linear_speed: float = 0.10  # m/s
    max_yaw_rate: float = 1.0  # rad/s
    # m, TCP above the table.  The thesis keeps the start height fixed but does not give it;
    # 20 mm above the success height makes "success" mean "brought back up to where it started".
    start_height: float = 0.28
    start_square: float = 0.12  # m, side of the start square (§5.3)
    success_height: float = 0.26  # m, TCP above the table (§5.4)
    mockup_xy: tuple[float, float] = (0.40, 0.0)  # in front of the arm's base
    workspace_half: float = 0.15  # m, the TCP target stays within this of the mock-up in x and y
    ceiling: float = 0.40  # m, highest TCP target
    max_abs_yaw: float = 4.5  # rad, keeps the wrist (joint 6, +-2 pi) inside its range
    random_light: bool = True
    bond: AdhesiveBond = field(default_factory=AdhesiveBond)
    camera: CameraConfig = field(default_factory=CameraConfig)
    light: LightConfig = field(default_factory=LightConfig)

    def __post_init__(self) -> None:
        if not 0 < self.control_hz <= self.sim_hz:
            raise ValueError(f"control_hz must be in (0, sim_hz], got {self.control_hz}")


@dataclass(frozen=True)
class PlacedMockup:
    """A mock-up standing beside the target (chapter 7b's scenes): which one, where, turned how."""

    mockup_id: int
    xy: tuple[float, float]
    yaw: float


@dataclass
class TrialLayout:
    """Everything drawn at reset: a pure function of the mock-up and the episode's generator.

    The target mock-up stands at ``target_xy`` (the config's ``mockup_xy`` when None, as
    in chapter 5); ``neighbours`` stand beside it, each on its own root.
    """

    mockup_id: int
    mockup_yaw: float
    start_pos: np.ndarray
    start_yaw: float
    light_direction: tuple[float, float, float]
    light_colour: tuple[float, float, float]
    ambient: float
    diffuse: float
    target_xy: tuple[float, float] | None = None
    neighbours: tuple[PlacedMockup, ...] = ()


def sample_layout(config: XArmPickConfig, mockup_id: int, rng: np.random.Generator) -> TrialLayout:
    """Start position in the square, mock-up yaw, then the light: always drawn in this order."""
    half = config.start_square / 2
    offset = rng.uniform(-half, half, size=2)
    mockup_yaw = rng.uniform(-math.pi, math.pi)
    direction, colour, ambient, diffuse = config.light.sample(rng, config.random_light)
    start = np.array([config.mockup_xy[0] + offset[0], config.mockup_xy[1] + offset[1], config.start_height])
    return TrialLayout(int(mockup_id), float(mockup_yaw), start, 0.0, direction, colour, ambient, diffuse)


class XArmPickEnv(gym.Env):
    """Gymnasium environment of the chapter-5 analogue (one mock-up, xArm6, eye-in-hand RGB).

    reset(options={"rng": generator, "mockup_id": 1..5, "control_hz": f}) picks the
    episode; `mockup_id` defaults to 1 and `control_hz` to the config's.  A scene with
    several mock-ups is given whole instead, as ``options={"layout": TrialLayout(...)}``
    (chapter 7b); the target is the layout's ``mockup_id``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 3}

    def __init__(
        self,
        config: XArmPickConfig | None = None,
        render_images: bool = True,
        mockups: dict[int, MockupGeometry] | None = None,
    ):
        self.config = config or XArmPickConfig()
        self.render_images = render_images
        self.mockups = dict(mockups or MOCKUPS)
        cfg = self.config
        self.observation_space = gym.spaces.Dict(
            {
                "rgb": gym.spaces.Box(0, 255, (IMAGE_HEIGHT, IMAGE_WIDTH, 3), np.uint8),
                "ee_pos": gym.spaces.Box(-np.inf, np.inf, (3,), np.float32),
                "ee_yaw": gym.spaces.Box(-np.inf, np.inf, (1,), np.float32),
                "grip": gym.spaces.Box(0.0, 1.0, (1,), np.float32),
            }
        )
        high = np.array([cfg.max_linear_speed] * 3 + [cfg.max_yaw_rate, 1.0], np.float32)
        low = -high
        low[4] = 0.0
        self.action_space = gym.spaces.Box(low, high, dtype=np.float32)
        self._client = bullet_client.BulletClient(connection_mode=pb.DIRECT)
        self._texture_path = soil_texture_path()
        self.control_hz = float(cfg.control_hz)
        self.layout: TrialLayout | None = None

    # ------------------------------------------------------------------ set-up
    def _build_scene(self, layout: TrialLayout) -> None:
        c, cfg = self._client, self.config
        c.resetSimulation()
        c.setGravity(0, 0, -9.81)
        c.setPhysicsEngineParameter(fixedTimeStep=1.0 / cfg.sim_hz, numSolverIterations=60)
        half = [0.6, 0.6, 0.01]
        table_xy = [cfg.mockup_xy[0], cfg.mockup_xy[1]]
        self.table = c.createMultiBody(
            0,
            c.createCollisionShape(pb.GEOM_BOX, halfExtents=half),
            c.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=[1, 1, 1, 1]),
            basePosition=[*table_xy, -0.01],
        )
        c.changeVisualShape(self.table, -1, textureUniqueId=c.loadTexture(self._texture_path))
        self.geometry = self.mockups[layout.mockup_id]
        target_xy = layout.target_xy if layout.target_xy is not None else cfg.mockup_xy
        # The target first: chapter 5's scene is this one body alone.
        self.placed = [BondedMockup(c, self.table, self.geometry, cfg.bond, target_xy, layout.mockup_yaw)]
        for other in layout.neighbours:
            if other.mockup_id not in self.mockups:
                raise ValueError(f"unknown neighbour mock-up {other.mockup_id}; have {sorted(self.mockups)}")
            self.placed.append(
                BondedMockup(c, self.table, self.mockups[other.mockup_id], cfg.bond, other.xy, other.yaw)
            )
        self.robot = c.loadURDF(robot.robot_urdf_path(), useFixedBase=True)
        names = robot.joint_indices(c, self.robot)
        self.arm_joints = [names[n] for n in robot.ARM_JOINT_NAMES]
        self.pad_joints = [names[n] for n in robot.FINGER_JOINT_NAMES]
        self.tcp_link = names[robot.TCP_LINK_NAME]
        self.gripper_link = names[robot.GRIPPER_LINK_NAME]
        for joint in self.pad_joints:
            c.resetJointState(self.robot, joint, robot.FINGER_TRAVEL)
        # The real pads are one linkage: they move symmetrically, never together sideways.
        gear = c.createConstraint(
            self.robot,
            self.pad_joints[0],
            self.robot,
            self.pad_joints[1],
            pb.JOINT_GEAR,
            [0, 1, 0],
            [0, 0, 0],
            [0, 0, 0],
        )
        c.changeConstraint(gear, gearRatio=-1, erp=0.2, maxForce=100)
        self.target_pos = layout.start_pos.astype(float).copy()
        self.target_yaw = float(layout.start_yaw)
        self._place_arm(self.target_pos, self.target_yaw)
        self.closed = False

    def _place_arm(self, pos: np.ndarray, yaw: float) -> None:
        """Put the arm at the IK solution of a TCP pose, at rest (used at reset)."""
        c = self._client
        rest = (0.0, -0.3, -1.0, 0.0, 1.3, 0.0)
        for joint, value in zip(self.arm_joints, rest):
            c.resetJointState(self.robot, joint, value)
        for _ in range(4):
            q = self._ik(pos, yaw, iterations=100)
            for joint, value in zip(self.arm_joints, q):
                c.resetJointState(self.robot, joint, value)
        self._q_target = np.array(q)

    def _ik(self, pos, yaw, iterations: int = IK_ITERATIONS) -> np.ndarray:
        c = self._client
        q = np.asarray(
            c.calculateInverseKinematics(
                self.robot,
                self.tcp_link,
                list(pos),
                down_quat(yaw),
                maxNumIterations=iterations,
                residualThreshold=1e-6,
            )
        )[:6]
        current = c.getJointState(self.robot, self.arm_joints[5])[0]
        q[5] = current + wrap_angle(q[5] - current)  # the wrist turns the short way, never by 2 pi
        return q

    # ------------------------------------------------------------------ physics
    # The target's bond, as chapter 5 reads it.
    @property
    def target(self) -> BondedMockup:
        return self.placed[0]

    @property
    def mockup(self) -> int:
        return self.target.body

    @property
    def rooted(self) -> bool:
        return self.target.rooted

    @property
    def max_twist(self) -> float:
        return self.target.max_twist

    @property
    def break_time(self) -> float | None:
        return self.target.break_time

    def _update_bonds(self) -> None:
        for placed in self.placed:
            if placed.rooted:
                placed.update_bond(self.elapsed)

    def _drive(self, action: np.ndarray, dt: float) -> None:
        """Advance the commanded TCP pose by one physics step and servo the arm and pads to it."""
        cfg, c = self.config, self._client
        lin = np.clip(action[:3], -cfg.max_linear_speed, cfg.max_linear_speed)
        yaw_rate = float(np.clip(action[3], -cfg.max_yaw_rate, cfg.max_yaw_rate))
        target = self.target_pos + gripper_to_world(lin, self.target_yaw) * dt
        centre = np.asarray(cfg.mockup_xy)
        target[:2] = np.clip(target[:2], centre - cfg.workspace_half, centre + cfg.workspace_half)
        target[2] = float(np.clip(target[2], robot.PAD_BELOW_TCP + 0.003, cfg.ceiling))  # pad tips stop at the table
        self.target_pos = target
        self.target_yaw = float(np.clip(self.target_yaw + yaw_rate * dt, -cfg.max_abs_yaw, cfg.max_abs_yaw))
        q = self._ik(self.target_pos, self.target_yaw)
        c.setJointMotorControlArray(
            self.robot,
            self.arm_joints,
            pb.POSITION_CONTROL,
            targetPositions=q.tolist(),
            targetVelocities=((q - self._q_target) / dt).tolist(),
            forces=list(robot.ARM_EFFORT),
            positionGains=[0.3] * 6,
            velocityGains=[1.0] * 6,
        )
        self._q_target = q
        for joint in self.pad_joints:
            if self.closed:
                # A stalled velocity motor pushes with exactly its force limit: the regulated grip.
                c.setJointMotorControl2(
                    self.robot, joint, pb.VELOCITY_CONTROL, targetVelocity=-0.08, force=cfg.grip_force_limit
                )
            else:
                c.setJointMotorControl2(
                    self.robot,
                    joint,
                    pb.POSITION_CONTROL,
                    targetPosition=robot.FINGER_TRAVEL,
                    force=20.0,
                    maxVelocity=0.1,
                )

    # ------------------------------------------------------------------ sensing
    def tcp_pose(self) -> tuple[np.ndarray, float]:
        state = self._client.getLinkState(self.robot, self.tcp_link, computeForwardKinematics=1)
        return np.asarray(state[4]), quat_yaw(state[5])

    def grip_opening(self) -> float:
        """Pad opening as a fraction of the full stroke (1 open, 0 shut)."""
        q = [self._client.getJointState(self.robot, j)[0] for j in self.pad_joints]
        return float(np.clip(sum(q) / (2 * robot.FINGER_TRAVEL), 0.0, 1.0))

    def grip_force(self) -> float:
        """Mean normal force (N) of the two pads on the target mock-up."""
        return 0.5 * sum(sum(p[9] for p in pad) for pad in self.target.pad_contacts(self.robot, self.pad_joints))

    def held(self, index: int = 0) -> bool:
        """Both pads touch mock-up ``index`` (0, the target)."""
        return all(self.placed[index].pad_contacts(self.robot, self.pad_joints))

    def mockup_pose(self) -> dict:
        """The target's cap centre, stem-base point and the yaw of its tilt, from the simulation."""
        return self.target.pose()

    def on_table(self) -> bool:
        return self.target.on_table()

    def _camera(self) -> tuple[list, list]:
        cam, c = self.config.camera, self._client
        state = c.getLinkState(self.robot, self.gripper_link, computeForwardKinematics=1)
        pos, quat = state[4], state[5]
        rot = np.asarray(pb.getMatrixFromQuaternion(quat)).reshape(3, 3)
        eye = np.asarray(pos) + rot @ np.array([cam.offset_x, 0.0, cam.offset_z])
        look = rot @ np.array([-math.sin(cam.pitch), 0.0, math.cos(cam.pitch)])
        up = rot @ np.array([1.0, 0.0, 0.0])  # image "up" points away from the gripper body
        view = c.computeViewMatrix(eye.tolist(), (eye + look).tolist(), up.tolist())
        proj = c.computeProjectionMatrixFOV(cam.fov_deg, IMAGE_WIDTH / IMAGE_HEIGHT, cam.near, cam.far)
        return view, proj

    def project(self, point) -> np.ndarray:
        """The eye-in-hand image position (u across, v down, in pixels) of a world point:
        the ground truth that a tracked pixel is compared with."""
        view, proj = self._camera()
        # pybullet's matrices are column-major 4x4 lists.
        world_to_clip = np.asarray(proj).reshape(4, 4).T @ np.asarray(view).reshape(4, 4).T
        clip = world_to_clip @ np.append(np.asarray(point, np.float64), 1.0)
        ndc = clip[:2] / clip[3]
        return np.array([(ndc[0] + 1.0) / 2.0 * IMAGE_WIDTH, (1.0 - ndc[1]) / 2.0 * IMAGE_HEIGHT])

    def render_rgb(self) -> np.ndarray:
        """The eye-in-hand RGB image (tiny renderer, no shadows)."""
        if not self.render_images:
            return np.zeros((IMAGE_HEIGHT, IMAGE_WIDTH, 3), np.uint8)
        rgba = self.camera_image()[2]
        return np.asarray(rgba, np.uint8).reshape(IMAGE_HEIGHT, IMAGE_WIDTH, 4)[:, :, :3].copy()

    def camera_image(self):
        """pybullet's getCameraImage of the eye-in-hand camera, under the trial's lighting."""
        lay = self.layout
        view, proj = self._camera()
        return self._client.getCameraImage(
            IMAGE_WIDTH,
            IMAGE_HEIGHT,
            view,
            proj,
            renderer=pb.ER_TINY_RENDERER,
            flags=pb.ER_NO_SEGMENTATION_MASK,
            lightDirection=list(lay.light_direction),
            lightColor=list(lay.light_colour),
            lightAmbientCoeff=lay.ambient,
            lightDiffuseCoeff=lay.diffuse,
            lightSpecularCoeff=0.05,
            shadow=0,
        )

    def render(self) -> np.ndarray:
        """Gymnasium's render(): the eye-in-hand image ("rgb_array")."""
        return self.render_rgb()

    def _observation(self) -> dict:
        pos, yaw = self.tcp_pose()
        return {
            "rgb": self.render_rgb(),
            "ee_pos": pos.astype(np.float32),
            "ee_yaw": np.array([yaw], np.float32),
            "grip": np.array([self.grip_opening()], np.float32),
        }

    def state(self) -> dict:
        """Privileged state: what the rule-based expert, the tests and the figures use."""
        pos, yaw = self.tcp_pose()
        pose = self.mockup_pose()
        state = {
            "time": self.elapsed,
            "ee_pos": pos,
            "ee_yaw": yaw,
            "target_pos": self.target_pos.copy(),
            "target_yaw": self.target_yaw,
            "grip": self.grip_opening(),
            "grip_force": self.grip_force(),
            "closed": self.closed,
            "mockup_id": self.layout.mockup_id,
            "geometry": self.geometry,
            "cap_centre": pose["cap_centre"],
            "tilt_yaw": pose["tilt_yaw"],
            "mockup_body_yaw": pose["body_yaw"],
            "bond_intact": self.rooted,
            "bond_damage": self.config.bond.damage(self.max_twist),
            "held": self.held(),
            "success": self.is_success(),
        }
        if len(self.placed) > 1:  # chapter 7b: every mock-up's cap, and which one is up
            state["caps"] = np.array([p.pose()["cap_centre"] for p in self.placed])
            state["picked_mockup"] = self.picked_mockup()
        return state

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        rng = options.get("rng", np.random.default_rng(seed) if seed is not None else self.np_random)
        self.control_hz = float(options.get("control_hz", self.config.control_hz))
        if not 0 < self.control_hz <= self.config.sim_hz:
            raise ValueError(f"control_hz must be in (0, {self.config.sim_hz}], got {self.control_hz}")
        layout = options.get("layout")
        mockup_id = int(layout.mockup_id if layout is not None else options.get("mockup_id", 1))
        if mockup_id not in self.mockups:
            raise ValueError(f"unknown mock-up {mockup_id}; have {sorted(self.mockups)}")
        self.layout = layout if layout is not None else sample_layout(self.config, mockup_id, rng)
        self.elapsed = 0.0
        self.steps = 0
        self._build_scene(self.layout)
        # Let the arm settle on its targets and the mock-up on its bond (not counted as time).
        hold = np.zeros(ACTION_DIM)
        for _ in range(self.config.sim_hz // 10):
            self._drive(hold, 1.0 / self.config.sim_hz)
            self._update_bonds()
            self._client.stepSimulation()
        return self._observation(), {"state": self.state()}

    def step(self, action):
        cfg = self.config
        action = np.asarray(action, np.float64).reshape(ACTION_DIM)
        self.closed = bool(action[4] > cfg.close_threshold)
        dt = 1.0 / cfg.sim_hz
        n = hold_physics_steps(self.steps, self.config.sim_hz, self.control_hz)
        for _ in range(n):
            self._drive(action, dt)
            self._update_bonds()
            self._client.stepSimulation()
        self.steps += 1
        self.elapsed += n * dt
        success = self.is_success()
        # With neighbours in the scene, picking one of them ends the trial too (a failure).
        wrong = len(self.placed) > 1 and self.picked_mockup() not in (None, 0)
        truncated = self.elapsed >= cfg.max_seconds - 1e-9 and not (success or wrong)
        obs = self._observation()
        info = {"state": self.state(), "success": success, "duration": n * dt}
        return obs, float(success), success or wrong, truncated, info

    def is_success(self) -> bool:
        """TCP above `success_height`, the bond broken, both pads on the mock-up, off the table."""
        return self.picked(0)

    def picked(self, index: int) -> bool:
        """Mock-up ``index`` (0, the target) pulled off its root and held up off the table."""
        placed = self.placed[index]
        if placed.rooted:
            return False
        return self.tcp_pose()[0][2] > self.config.success_height and self.held(index) and not placed.on_table()

    def picked_mockup(self) -> int | None:
        """The index of the mock-up held up off its root (0, the target), or None."""
        return next((i for i in range(len(self.placed)) if self.picked(i)), None)

    def close(self) -> None:
        try:
            self._client.disconnect()
        except pb.error:
            pass
