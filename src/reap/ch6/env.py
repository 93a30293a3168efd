"""GantryPick: the chapter-6 task, a simulated analogue of the cartesian robot of §6.2.

A gantry (prismatic x, y, z and the gripper's twist, see `reap.ch6.gripper`) carries a
soft three-finger gripper with a camera in its palm, looking down between the fingers.
Below it stands a cluster of 2-5 mushrooms (`reap.ch6.clusters`); the first is the
target, rooted by chapter 4's spring root, which a pull alone cannot break under the
gripper's force limit but a twist can.

Action (5-D): v_x, v_y, v_z (m/s, world frame), omega_yaw (rad/s) and the inflation
valve (open, i.e. fingers pressurised, when > `inflate_threshold`).  The commanded
joint positions are integrated at every physics step and the joints servo to them.

Observation: `rgb` (56x84x3 uint8, the in-palm camera; 56x84 so that two stride-2
convolutions give the thesis's 14x21 VQ grid) and `z` (the z encoder: the TCP's height
above the soil, m).  The TCP is the point on the palm axis level with the open
fingertips; the *grasp point* is where the TCP should be for a firm grasp: above the
target's stem, level with its cap's widest circle.  The quantity the models learn is
the grasp point relative to the TCP, in the gripper frame (`state()["target_rel"]`).

Randomisation per episode (`sample_layout`, a pure function of the generator): the
cluster, the gripper's start (above the target, in a disc and a height band), the
fingers' drift (ageing offsets and hysteresis widths) and the light.

Success (§6.4): after the lift, the target has been outrooted, is at least
`lift_height` above where it stood, and at least two fingers still touch it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
import pybullet as pb
from pybullet_utils import bullet_client

from reap.ch6 import gripper as gg
from reap.ch6.architecture import IMAGE_HEIGHT, IMAGE_WIDTH
from reap.ch6.clusters import Cluster, ClusterConfig, cap_mesh_path, grasp_height, sample_cluster
from reap.ch6.gantry_urdf import load_gantry
from reap.sims.mushroom import ROOTED_BODY_LINK, apply_root_spring, load_mushroom, outroot
from reap.sims.soil import soil_texture_path
from reap.sims.xarm.pick import LightConfig

ACTION_DIM = 5
# Driven by torques: every finger's bending joints (root curl, then bends), then the sways.
_FINGER_JOINTS = [joint for joints in gg.BENDING_JOINTS for joint in joints] + list(gg.SWAY_JOINTS)


@dataclass(frozen=True)
class GantryCameraConfig:
    """The in-palm camera: on the palm axis, looking straight down, image up = palm +x."""

    fov_deg: float = 70.0  # vertical; ~92 deg across, so the open fingertips are in view
    near: float = 0.004
    far: float = 0.6
    below_palm: float = 0.002


@dataclass(frozen=True)
class StartConfig:
    """Where servoing starts: above the grasp point, within a disc, in a height band."""

    xy_radius: float = 0.03  # m, uniform over the disc
    height: tuple[float, float] = (0.07, 0.11)  # m above the grasp point


@dataclass(frozen=True)
class GantryPickConfig:
    # 480 Hz: the axial root spring of the smallest mushroom (k ~1.4 kN/m on ~6 g) has
    # omega ~500 rad/s, and an explicit spring needs omega dt well below 2.
    sim_hz: int = 480
    control_hz: int = 15  # 16,680 pairs in ~20 min of spirals (§6.3) is ~14 Hz
    max_seconds: float = 60.0
    max_speed: float = 0.06  # m/s per axis
    max_yaw_rate: float = 1.5  # rad/s
    inflate_threshold: float = 0.5
    workspace_half: float = 0.15  # m, TCP targets stay within this of the target in x and y
    z_range: tuple[float, float] = (0.004, 0.35)  # m, TCP height (the tips stop just above the soil)
    lift_height: float = 0.03  # m, success: the target raised this far and still held
    # Once the twist has broken the root, the stem still has to slide out of the casing
    # soil: up to `casing_force` against upward motion (saturating at `casing_speed`)
    # until the stem base has risen `casing_depth`.  The lift therefore needs a real
    # grip, which a grasp well above the cap's widest circle does not give.
    casing_force: float = 1.0  # N
    casing_depth: float = 0.008  # m
    casing_speed: float = 0.005  # m/s
    neighbour_lean_torque: float = 0.01  # N m: a neighbour leans once pushed with ~0.5 N at its cap
    hold_fingers: int = 2  # fingers that must touch the target for it to count as held
    random_light: bool = True
    gripper: gg.SoftGripperParams = field(default_factory=gg.SoftGripperParams)
    drift: gg.DriftParams = field(default_factory=gg.DriftParams)
    cluster: ClusterConfig = field(default_factory=ClusterConfig)
    camera: GantryCameraConfig = field(default_factory=GantryCameraConfig)
    light: LightConfig = field(default_factory=LightConfig)
    start: StartConfig = field(default_factory=StartConfig)

    def __post_init__(self) -> None:
        if self.sim_hz % self.control_hz:
            raise ValueError("sim_hz must be a multiple of control_hz")


@dataclass
class GantryLayout:
    """Everything drawn at reset."""

    cluster: Cluster
    start_offset: np.ndarray  # TCP start relative to the grasp point (world frame, m)
    drift_ageing: np.ndarray  # (3, 2) m
    drift_widths: np.ndarray  # (3,) m
    light_direction: tuple[float, float, float]
    light_colour: tuple[float, float, float]
    ambient: float
    diffuse: float

    @property
    def n_mushrooms(self) -> int:
        return len(self.cluster.mushrooms)

    def to_dict(self) -> dict:
        return {
            **self.cluster.to_dict(),
            "start_offset": [float(v) for v in self.start_offset],
            "drift_ageing": self.drift_ageing.tolist(),
            "drift_widths": self.drift_widths.tolist(),
            "light_direction": list(self.light_direction),
            "light_colour": list(self.light_colour),
            "ambient": self.ambient,
            "diffuse": self.diffuse,
        }


def sample_layout(config: GantryPickConfig, rng: np.random.Generator, n_mushrooms: int | None = None) -> GantryLayout:
    """Cluster size (unless given), cluster, start, drift, light: always drawn in this order."""
    drawn_n = int(rng.integers(config.cluster.sizes[0], config.cluster.sizes[1] + 1))
    n = drawn_n if n_mushrooms is None else int(n_mushrooms)
    cluster = sample_cluster(rng, n, config.cluster)
    angle = rng.uniform(-math.pi, math.pi)
    radius = config.start.xy_radius * math.sqrt(rng.uniform())
    height = rng.uniform(*config.start.height)
    start = np.array([radius * math.cos(angle), radius * math.sin(angle), height])
    drift = gg.FingerDrift.sample(config.drift, rng, np.zeros(2))
    direction, colour, ambient, diffuse = config.light.sample(rng, config.random_light)
    return GantryLayout(cluster, start, drift.ageing, drift.widths, direction, colour, ambient, diffuse)


def _yaw_matrix(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class GantryPickEnv(gym.Env):
    """Gymnasium environment of the chapter-6 analogue.

    reset(options={"rng": generator, "n_mushrooms": 2..5, "layout": GantryLayout,
    "start": "layout" | "grasp" | (3,) TCP offset from the grasp point}) picks the
    episode; "grasp" puts the TCP at the grasp point (spiral collection).  Episodes are
    only truncated (at `max_seconds`): when a trial ends is the rollout's decision.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 15}

    def __init__(self, config: GantryPickConfig | None = None, render_images: bool = True):
        self.config = config or GantryPickConfig()
        cfg = self.config
        self.render_images = render_images
        self.observation_space = gym.spaces.Dict(
            {
                "rgb": gym.spaces.Box(0, 255, (IMAGE_HEIGHT, IMAGE_WIDTH, 3), np.uint8),
                "z": gym.spaces.Box(-0.05, 0.6, (1,), np.float32),  # the z slide's travel
            }
        )
        high = np.array([cfg.max_speed] * 3 + [cfg.max_yaw_rate, 1.0], np.float32)
        low = -high
        low[4] = 0.0
        self.action_space = gym.spaces.Box(low, high, dtype=np.float32)
        self._client = bullet_client.BulletClient(connection_mode=pb.DIRECT)
        self._texture_path = soil_texture_path()
        self._substeps = cfg.sim_hz // cfg.control_hz
        self.layout: GantryLayout | None = None

    # ------------------------------------------------------------------ set-up
    def _build_scene(self, layout: GantryLayout, start_tcp: np.ndarray) -> None:
        c, cfg = self._client, self.config
        c.resetSimulation()
        c.setGravity(0, 0, -9.81)
        c.setPhysicsEngineParameter(fixedTimeStep=1.0 / cfg.sim_hz, numSolverIterations=50)
        half = [0.6, 0.6, 0.01]
        self.soil = c.createMultiBody(
            0,
            c.createCollisionShape(pb.GEOM_BOX, halfExtents=half),
            c.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=[1, 1, 1, 1]),
            basePosition=[0, 0, -0.01],
        )
        c.changeVisualShape(self.soil, -1, textureUniqueId=c.loadTexture(self._texture_path))
        mesh = cap_mesh_path()
        target = layout.cluster.target
        self.target_params = target.params
        self.target = load_mushroom(
            c, target.params, rooted=True, position=[*target.xy, 0.0], soil=self.soil, cap_mesh=mesh
        )
        self.neighbours = [self._load_neighbour(m.params, m.xy, mesh) for m in layout.cluster.neighbours]
        self.rooted = True
        self.peak_stress = 0.0
        self.outroot_time: float | None = None
        self.gantry = load_gantry(c, cfg.gripper)
        for joint in _FINGER_JOINTS:
            c.setJointMotorControl2(self.gantry, joint, pb.VELOCITY_CONTROL, force=0)
        self.drift = gg.FingerDrift(layout.drift_ageing, layout.drift_widths, start_tcp[:2])
        self.pressure = 0.0
        self.inflating = False
        self._teleport(start_tcp, 0.0)
        self.grasp_point_start = self.grasp_point()
        self.target_base_start = self._target_base()[0].copy()

    def _load_neighbour(self, params, xy, mesh: str) -> int:
        """A rooted neighbour whose root is pybullet's own joint servo (no per-step cost).

        It stands firm up to `neighbour_lean_torque` and leans beyond it, coming back
        when released; it never outroots.  A finger sweeping round in the twist would
        otherwise jam against an immovable neighbour.
        """
        c = self._client
        body = load_mushroom(c, params, rooted=True, position=[*xy, 0.0], soil=self.soil, cap_mesh=mesh)
        torque = self.config.neighbour_lean_torque
        c.setJointMotorControlMultiDof(
            body,
            0,
            pb.POSITION_CONTROL,
            targetPosition=[0, 0, 0, 1],
            targetVelocity=[0, 0, 0],
            positionGain=0.02,
            velocityGain=1.0,
            force=[torque, torque, torque],
        )
        c.setJointMotorControl2(body, 1, pb.POSITION_CONTROL, targetPosition=0.0, force=50.0)
        return body

    def _teleport(self, tcp: np.ndarray, yaw: float) -> None:
        """Put the gantry (and resting fingers) at a pose, at rest; commands follow it."""
        c = self._client
        for joint, value in zip(gg.GANTRY_JOINTS, (*tcp, yaw)):
            c.resetJointState(self.gantry, joint, float(value))
        curl_rest, sway_rest = self._rest = self._rest_angles(np.asarray(tcp[:2]), yaw)
        for i in range(gg.FINGER_COUNT):
            c.resetJointState(self.gantry, gg.CURL_JOINTS[i], float(curl_rest[i]))
            c.resetJointState(self.gantry, gg.SWAY_JOINTS[i], float(sway_rest[i]))
            for joint in gg.BEND_JOINTS[i]:
                c.resetJointState(self.gantry, joint, 0.0)  # the open finger is straight
        self.command = np.array([*tcp, yaw], float)

    def teleport(self, tcp, yaw: float = 0.0) -> None:
        """Move the gantry to a TCP pose instantly (rendering datasets; no physics step)."""
        tcp = np.asarray(tcp, float)
        self.drift.reset_play(tcp[:2])
        self._teleport(tcp, yaw)

    def _rest_angles(self, palm_xy: np.ndarray, yaw: float) -> tuple[np.ndarray, np.ndarray]:
        return gg.rest_angles(self.drift.tip_offsets(palm_xy, yaw))

    def _update_drift(self) -> None:
        """Advance the hysteresis with the palm's position and refresh the fingers' rest angles.

        Once per control step: within a step the palm moves in a straight line, so the
        play operator's state at the step's end is the same as if it were updated finer.
        """
        tcp, yaw = self.tcp_pose()
        self.drift.update(tcp[:2])
        self._rest = self._rest_angles(tcp[:2], yaw)

    # ------------------------------------------------------------------ physics
    def _physics_step(self, velocity: np.ndarray, dt: float) -> None:
        c, cfg = self._client, self.config
        cmd = self.command.copy()
        cmd[:4] += velocity * dt
        centre = np.asarray(self.layout.cluster.target.xy)
        cmd[:2] = np.clip(cmd[:2], centre - cfg.workspace_half, centre + cfg.workspace_half)
        cmd[2] = float(np.clip(cmd[2], *cfg.z_range))
        rate = (cmd - self.command) / dt
        self.command = cmd
        c.setJointMotorControlArray(
            self.gantry,
            list(gg.GANTRY_JOINTS),
            pb.POSITION_CONTROL,
            targetPositions=cmd.tolist(),
            targetVelocities=rate.tolist(),
            forces=[500.0, 500.0, 500.0, 50.0],
            positionGains=[0.5] * 4,
            velocityGains=[1.0] * 4,
        )
        # Pneumatics: first-order fill / vent towards the valve state.
        goal = 1.0 if self.inflating else 0.0
        self.pressure += (goal - self.pressure) * (1.0 - math.exp(-dt / cfg.gripper.pressure_time_constant))
        states = c.getJointStates(self.gantry, _FINGER_JOINTS)
        n_bending = gg.FINGER_COUNT * gg.FINGER_SEGMENTS
        bending = np.array([s[0] for s in states[:n_bending]]).reshape(gg.FINGER_COUNT, gg.FINGER_SEGMENTS)
        bending_rate = np.array([s[1] for s in states[:n_bending]]).reshape(gg.FINGER_COUNT, gg.FINGER_SEGMENTS)
        sway = np.array([s[0] for s in states[n_bending:]])
        sway_rate = np.array([s[1] for s in states[n_bending:]])
        curl_rest, sway_rest = self._rest
        t_bend, t_sway = gg.finger_torques(
            cfg.gripper, self.pressure, bending, bending_rate, sway, sway_rate, curl_rest, sway_rest, dt
        )
        c.setJointMotorControlArray(
            self.gantry, _FINGER_JOINTS, pb.TORQUE_CONTROL, forces=np.concatenate([t_bend.ravel(), t_sway]).tolist()
        )
        if self.rooted:
            loads = apply_root_spring(c, self.target, self.target_params, dt=dt)
            self.peak_stress = max(self.peak_stress, loads.sigma_vm)
            if loads.sigma_vm > self.target_params.yield_stress:
                self.target = outroot(c, self.target, self.target_params, cap_mesh=cap_mesh_path())
                self.rooted = False
                self.outroot_time = self.elapsed
        else:
            self._casing_drag()
        c.stepSimulation()

    def _casing_drag(self) -> None:
        """Resistance of the casing soil to an outrooted stem still in it (see the config)."""
        cfg, c = self.config, self._client
        if self._target_base()[0][2] - self.target_base_start[2] >= cfg.casing_depth:
            return
        v_z = c.getBaseVelocity(self.target)[0][2]
        force = -cfg.casing_force * float(np.clip(v_z / cfg.casing_speed, 0.0, 1.0))
        if force:
            pos = c.getBasePositionAndOrientation(self.target)[0]
            c.applyExternalForce(self.target, -1, [0.0, 0.0, force], pos, pb.WORLD_FRAME)

    # ------------------------------------------------------------------ sensing
    def tcp_pose(self) -> tuple[np.ndarray, float]:
        """TCP position (the x, y, z joint readings) and the twist angle."""
        states = self._client.getJointStates(self.gantry, list(gg.GANTRY_JOINTS))
        return np.array([s[0] for s in states[:3]]), float(states[3][0])

    def _target_base(self) -> tuple[np.ndarray, np.ndarray]:
        """World position and rotation of the target's stem-base frame."""
        c = self._client
        if self.rooted:
            state = c.getLinkState(self.target, ROOTED_BODY_LINK, computeForwardKinematics=1)
            return np.asarray(state[4]), np.asarray(pb.getMatrixFromQuaternion(state[5])).reshape(3, 3)
        pos, quat = c.getBasePositionAndOrientation(self.target)
        rot = np.asarray(pb.getMatrixFromQuaternion(quat)).reshape(3, 3)
        inertial = np.asarray(c.getDynamicsInfo(self.target, -1)[3])
        return np.asarray(pos) - rot @ inertial, rot

    def grasp_point(self) -> np.ndarray:
        """World position where the TCP grasps the target best (above the stem, at the cap's equator)."""
        base, rot = self._target_base()
        return base + rot @ np.array([0.0, 0.0, grasp_height(self.target_params)])

    def target_rel(self) -> np.ndarray:
        """The grasp point relative to the TCP, in the gripper frame (what the models predict)."""
        tcp, yaw = self.tcp_pose()
        return _yaw_matrix(yaw).T @ (self.grasp_point() - tcp)

    def tip_positions(self) -> np.ndarray:
        """(3, 3) world positions of the fingertip sphere centres."""
        c, out = self._client, []
        for link in gg.TIP_LINKS:
            pos, quat = c.getLinkState(self.gantry, link, computeForwardKinematics=1)[4:6]
            rot = np.asarray(pb.getMatrixFromQuaternion(quat)).reshape(3, 3)
            out.append(np.asarray(pos) + rot @ np.array([0.0, 0.0, -gg.SEGMENT_SPACING]))
        return np.array(out)

    def tip_displacements(self) -> np.ndarray:
        """(3, 3) fingertip displacement from where undeflected, un-drifted fingers would be."""
        tcp, yaw = self.tcp_pose()
        nominal = tcp[None, :] + gg.nominal_tip_positions(yaw)
        return self.tip_positions() - nominal

    def _finger_contacts(self, body: int, finger: int) -> list:
        c = self._client
        return [
            p
            for link in gg.FINGER_SEGMENT_LINKS[finger]
            for p in c.getContactPoints(self.gantry, body, linkIndexA=link)
        ]

    def fingers_on(self, body: int) -> list[bool]:
        """Per finger: does any of its segments touch `body`?"""
        return [bool(self._finger_contacts(body, i)) for i in range(gg.FINGER_COUNT)]

    def neighbour_contacts(self) -> list[bool]:
        """Per finger: does it touch any neighbour?"""
        touching = [False] * gg.FINGER_COUNT
        for body in self.neighbours:
            touching = [a or b for a, b in zip(touching, self.fingers_on(body))]
        return touching

    def grip_force(self) -> float:
        """Total normal force (N) of the fingers on the target."""
        return float(sum(p[9] for i in range(gg.FINGER_COUNT) for p in self._finger_contacts(self.target, i)))

    def held(self) -> bool:
        return sum(self.fingers_on(self.target)) >= self.config.hold_fingers

    def lifted(self) -> float:
        """How far (m) the target's stem base is above where it stood."""
        return float(self._target_base()[0][2] - self.target_base_start[2])

    def is_success(self) -> bool:
        return (not self.rooted) and self.lifted() >= self.config.lift_height and self.held()

    def _camera(self) -> tuple[list, list]:
        cam, c = self.config.camera, self._client
        pos, quat = c.getLinkState(self.gantry, gg.PALM_LINK, computeForwardKinematics=1)[4:6]
        rot = np.asarray(pb.getMatrixFromQuaternion(quat)).reshape(3, 3)
        eye = np.asarray(pos) - rot[:, 2] * cam.below_palm
        view = c.computeViewMatrix(eye.tolist(), (eye - rot[:, 2]).tolist(), rot[:, 0].tolist())
        proj = c.computeProjectionMatrixFOV(cam.fov_deg, IMAGE_WIDTH / IMAGE_HEIGHT, cam.near, cam.far)
        return view, proj

    def _camera_image(self, segmentation: bool, width: int = IMAGE_WIDTH, height: int = IMAGE_HEIGHT):
        lay = self.layout
        view, proj = self._camera()
        flags = 0 if segmentation else pb.ER_NO_SEGMENTATION_MASK
        return self._client.getCameraImage(
            width,
            height,
            view,
            proj,
            renderer=pb.ER_TINY_RENDERER,
            flags=flags,
            lightDirection=list(lay.light_direction),
            lightColor=list(lay.light_colour),
            lightAmbientCoeff=lay.ambient,
            lightDiffuseCoeff=lay.diffuse,
            lightSpecularCoeff=0.05,
            shadow=0,
        )

    def render_rgb(self) -> np.ndarray:
        if not self.render_images:
            return np.zeros((IMAGE_HEIGHT, IMAGE_WIDTH, 3), np.uint8)
        rgba = self._camera_image(segmentation=False)[2]
        return np.asarray(rgba, np.uint8).reshape(IMAGE_HEIGHT, IMAGE_WIDTH, 4)[:, :, :3].copy()

    def render_labelled(self) -> tuple[np.ndarray, np.ndarray]:
        """The RGB image and its segmentation mask (pybullet body id per pixel, -1 = none)."""
        _, _, rgba, _, seg = self._camera_image(segmentation=True)
        rgb = np.asarray(rgba, np.uint8).reshape(IMAGE_HEIGHT, IMAGE_WIDTH, 4)[:, :, :3].copy()
        return rgb, np.asarray(seg, np.int64).reshape(IMAGE_HEIGHT, IMAGE_WIDTH)

    def render(self) -> np.ndarray:
        return self.render_rgb()

    def _observation(self) -> dict:
        tcp, _ = self.tcp_pose()
        return {"rgb": self.render_rgb(), "z": np.array([tcp[2]], np.float32)}

    def state(self) -> dict:
        """Privileged state: for the expert, the oracle, the tests and the figures."""
        tcp, yaw = self.tcp_pose()
        return {
            "time": self.elapsed,
            "tcp": tcp,
            "yaw": yaw,
            "command": self.command.copy(),
            "grasp_point": self.grasp_point(),
            "target_rel": self.target_rel(),
            "pressure": self.pressure,
            "inflating": self.inflating,
            "rooted": self.rooted,
            "held": self.held(),
            "lifted": self.lifted(),
            "grip_force": self.grip_force(),
            "peak_stress": self.peak_stress,
            "tip_displacements": self.tip_displacements(),
            "neighbour_contacts": self.neighbour_contacts(),
            "success": self.is_success(),
        }

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        rng = options.get("rng", np.random.default_rng(seed) if seed is not None else self.np_random)
        layout = options.get("layout") or sample_layout(self.config, rng, options.get("n_mushrooms"))
        self.layout = layout
        self.elapsed = 0.0
        self.steps = 0
        target = layout.cluster.target
        grasp = np.array([*target.xy, grasp_height(target.params)])
        start = options.get("start", "layout")
        if isinstance(start, str):
            if start not in ("layout", "grasp"):
                raise ValueError(f"start must be 'layout', 'grasp' or an offset, got {start!r}")
            offset = layout.start_offset if start == "layout" else np.zeros(3)
        else:
            offset = np.asarray(start, float).reshape(3)
        self._build_scene(layout, grasp + offset)
        # Let the fingers and the root settle (not counted as time).
        for _ in range(self._substeps):
            self._physics_step(np.zeros(4), 1.0 / self.config.sim_hz)
        return self._observation(), {"state": self.state()}

    def step(self, action):
        cfg = self.config
        action = np.asarray(action, np.float64).reshape(ACTION_DIM)
        velocity = np.empty(4)
        velocity[:3] = np.clip(action[:3], -cfg.max_speed, cfg.max_speed)
        velocity[3] = np.clip(action[3], -cfg.max_yaw_rate, cfg.max_yaw_rate)
        self.inflating = bool(action[4] > cfg.inflate_threshold)
        dt = 1.0 / cfg.sim_hz
        for _ in range(self._substeps):
            self._physics_step(velocity, dt)
        self._update_drift()
        self.steps += 1
        self.elapsed += self._substeps * dt
        truncated = self.elapsed >= cfg.max_seconds - 1e-9
        obs = self._observation()
        state = self.state()
        return obs, float(state["success"]), False, truncated, {"state": state, "success": state["success"]}

    def close(self) -> None:
        try:
            self._client.disconnect()
        except pb.error:
            pass
