"""MushroomPick: the chapter-4 PyBullet task with the Gymnasium API.

A floating Panda hand, held by a fixed constraint that the action drives in task space,
picks one mushroom rooted by a 4-DOF spring (see `reap.sims.mushroom`).  The fingers close
under a force limit (1 N by default), so pulling alone makes the cap slip out of the
fingers while twisting first raises the stem's von Mises stress past the yield stress
and outroots it.  The observation is one eye-in-hand image per step, 61x89, both as
grayscale and as a normalised depth map with edge-located noise; `proprio` carries what
a robot would measure about itself (not used by the image policies).

Action (8-D): linear velocity (3, m/s), angular velocity (3, rad/s, world frame),
close trigger (closed when > threshold) and desired finger force (N).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace

import cv2
import gymnasium as gym
import numpy as np
import pybullet as pb
from pybullet_utils import bullet_client

from reap.ch4 import panda_hand
from reap.sims.mushroom import (
    MushroomParams,
    apply_root_spring,
    load_mushroom,
    outroot,
)
from reap.sims.pose import quat_yaw
from reap.sims.soil import soil_noise, soil_texture_path

IMAGE_HEIGHT, IMAGE_WIDTH = 61, 89
ACTION_DIM = 8
DOWN = pb.getQuaternionFromEuler([math.pi, 0.0, 0.0])  # hand z-axis pointing at the soil


@dataclass(frozen=True)
class CameraParams:
    """Eye-in-hand camera, expressed in the hand frame (z along the fingers)."""

    offset_x: float = 0.055  # beside the fingers, off their closing (y) axis
    offset_z: float = 0.035
    pitch: float = math.radians(25.0)  # tilt towards the grasp point
    yaw: float = 0.0
    distance_scale: float = 1.0  # scales the offset: "distance to gripper"
    fov_deg: float = 75.0
    principal_dx: float = 0.0  # principal-point shift, fraction of the image size
    principal_dy: float = 0.0
    near: float = 0.01
    far: float = 0.6
    depth_range: float = 0.30  # metres mapped to [0, 1] in the depth image


@dataclass(frozen=True)
class EnvConfig:
    randomisation: str = "partial"  # "partial" | "full"
    sim_hz: int = 960
    control_hz: int = 20
    max_steps: int = 200
    finger_force_limit: float = 1.0  # N, the thesis's squeezing-force threshold
    close_threshold: float = 0.1  # the thesis thresholds the close trigger at 0.1
    max_linear_speed: float = 0.12  # m/s
    max_angular_speed: float = 1.5  # rad/s
    finger_friction: float = 1.0
    lift_height: float = 0.05  # success: outrooted cap lifted this far and still held
    start_xy_range: float = 0.035  # gripper start, around the mushroom (m)
    start_height_range: tuple[float, float] = (0.05, 0.09)  # fingertip clearance above the cap (m)
    start_yaw_range: float = 0.6  # rad
    camera_jitter: float = 0.05  # full randomisation: +-5 % on yaw, pitch, distance, principal point
    size_jitter: float = 0.10  # full randomisation: +-10 % mushroom size
    sample_material: bool = True  # full randomisation also draws E, nu from Table 4.1 ranges
    youngs_range: tuple[float, float] = (0.05e6, 0.15e6)
    poisson_range: tuple[float, float] = (0.3, 0.5)
    depth_noise_std: float = 0.08
    depth_dropout: float = 0.25
    mushroom: MushroomParams = field(default_factory=MushroomParams)
    camera: CameraParams = field(default_factory=CameraParams)

    def __post_init__(self) -> None:
        if self.randomisation not in ("partial", "full"):
            raise ValueError(f"randomisation must be 'partial' or 'full', got {self.randomisation!r}")
        if self.sim_hz % self.control_hz:
            raise ValueError("sim_hz must be a multiple of control_hz")


@dataclass
class EpisodeLayout:
    """Everything drawn at reset: a pure function of the episode's generator."""

    mushroom: MushroomParams
    camera: CameraParams
    mushroom_xy: np.ndarray
    start_pos: np.ndarray
    start_yaw: float


def _rotvec_to_quat(rotvec) -> tuple:
    angle = float(np.linalg.norm(rotvec))
    if angle < 1e-12:
        return (0.0, 0.0, 0.0, 1.0)
    axis = np.asarray(rotvec) / angle
    s = math.sin(angle / 2)
    return (axis[0] * s, axis[1] * s, axis[2] * s, math.cos(angle / 2))


def sample_layout(config: EnvConfig, rng: np.random.Generator) -> EpisodeLayout:
    """Draw one episode: gripper start always; camera, size and material under 'full'."""
    mushroom, camera = config.mushroom, config.camera
    mushroom_xy = np.zeros(2)
    # Draws happen in a fixed order whatever the randomisation, so 'partial' and 'full'
    # episodes with the same seed share their gripper start.
    offset = rng.uniform(-config.start_xy_range, config.start_xy_range, size=2)
    clearance = rng.uniform(*config.start_height_range)
    yaw = rng.uniform(-config.start_yaw_range, config.start_yaw_range)
    cam_jitter = rng.uniform(-config.camera_jitter, config.camera_jitter, size=5)
    size_factor = 1.0 + rng.uniform(-config.size_jitter, config.size_jitter)
    youngs = rng.uniform(*config.youngs_range)
    poisson = rng.uniform(*config.poisson_range)
    if config.randomisation == "full":
        mushroom = mushroom.scaled(size_factor)
        if config.sample_material:
            mushroom = replace(mushroom, youngs_modulus=youngs, poisson_ratio=poisson)
        camera = replace(
            camera,
            yaw=camera.yaw + cam_jitter[0] * math.pi,  # +-5 % of a half turn
            pitch=camera.pitch * (1.0 + cam_jitter[1]),
            distance_scale=camera.distance_scale * (1.0 + cam_jitter[2]),
            principal_dx=cam_jitter[3],
            principal_dy=cam_jitter[4],
        )
    hand_z = mushroom.top_height + clearance + panda_hand.FINGER_ORIGIN_Z + 0.054
    start = np.array([mushroom_xy[0] + offset[0], mushroom_xy[1] + offset[1], hand_z])
    return EpisodeLayout(mushroom, camera, mushroom_xy, start, yaw)


def projection_matrix(camera: CameraParams, width: int, height: int) -> list[float]:
    """OpenGL projection with a shifted principal point (column-major, as pybullet wants)."""
    f = 1.0 / math.tan(math.radians(camera.fov_deg) / 2.0)
    aspect = width / height
    n, fa = camera.near, camera.far
    cx, cy = 2.0 * camera.principal_dx, 2.0 * camera.principal_dy
    return [
        f / aspect,
        0,
        0,
        0,
        0,
        f,
        0,
        0,
        cx,
        cy,
        -(fa + n) / (fa - n),
        -1,
        0,
        0,
        -2 * fa * n / (fa - n),
        0,
    ]


def noisy_depth(
    depth_m: np.ndarray, depth_range: float, rng: np.random.Generator, std: float, dropout: float
) -> np.ndarray:
    """Normalise depth to [0, 1] and corrupt it near edges, as a structured-light camera does.

    Edges are found with Canny on the clean normalised depth, widened by one pixel; there
    each pixel gets Gaussian noise and, with probability `dropout`, becomes a hole (0).
    """
    depth = np.clip(depth_m / depth_range, 0.0, 1.0).astype(np.float32)
    edges = cv2.Canny((depth * 255).astype(np.uint8), 20, 60)
    band = cv2.dilate(edges, np.ones((3, 3), np.uint8)) > 0
    noise = rng.normal(0.0, std, size=depth.shape).astype(np.float32)
    holes = rng.random(size=depth.shape) < dropout
    noisy = depth.copy()
    noisy[band] += noise[band]
    noisy[band & holes] = 0.0
    return np.clip(noisy, 0.0, 1.0)


SOIL_HALF_SIZE = 0.5  # m, half the side of the soil square
SOIL_RELIEF_DEPTH = 0.015  # m, deepest hollow between the casing soil's crumbs
SOIL_MESH_STEP = 0.012  # m, grid spacing of the relief mesh


@functools.lru_cache(maxsize=1)
def soil_relief_mesh() -> dict:
    """Vertices, triangles, normals and texture coordinates of the casing soil's relief.

    The relief is what the depth camera sees of the soil: a flat floor is the same depth
    map at every gripper yaw, so a depth agent could not see its twist progress.  Heights
    lie in [-SOIL_RELIEF_DEPTH, 0]: the crumbs' tops are the collision box's top face, so
    nothing the fingers or the stem touch changes (the relief is visual only).
    """
    n = int(round(2 * SOIL_HALF_SIZE / SOIL_MESH_STEP)) + 1
    axis = np.linspace(-SOIL_HALF_SIZE, SOIL_HALF_SIZE, n)
    noise = cv2.resize(soil_noise(), (n, n), interpolation=cv2.INTER_AREA)
    # The texture's rows run along -y (image row 0 at the far edge); the relief follows it.
    height = -SOIL_RELIEF_DEPTH * (1.0 - noise[::-1, :])
    xs, ys = np.meshgrid(axis, axis)
    vertices = np.stack([xs, ys, height], axis=-1).reshape(-1, 3)
    dz_dy, dz_dx = np.gradient(height, SOIL_MESH_STEP)
    normals = np.stack([-dz_dx, -dz_dy, np.ones_like(height)], axis=-1)
    normals = (normals / np.linalg.norm(normals, axis=-1, keepdims=True)).reshape(-1, 3)
    uvs = np.stack(
        [(xs + SOIL_HALF_SIZE) / (2 * SOIL_HALF_SIZE), (ys + SOIL_HALF_SIZE) / (2 * SOIL_HALF_SIZE)], axis=-1
    ).reshape(-1, 2)
    corner = (np.arange(n - 1)[None, :] + n * np.arange(n - 1)[:, None]).ravel()
    # Two counter-clockwise triangles (seen from above) per grid cell.
    triangles = np.stack([corner, corner + 1, corner + n + 1, corner, corner + n + 1, corner + n], axis=-1)
    return {
        "vertices": vertices.tolist(),
        "indices": triangles.ravel().tolist(),
        "normals": normals.tolist(),
        "uvs": uvs.tolist(),
    }


class MushroomPickEnv(gym.Env):
    """Gymnasium environment of the chapter-4 picking task (one mushroom, floating hand)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, config: EnvConfig | None = None, render_images: bool = True):
        self.config = config or EnvConfig()
        self.render_images = render_images
        self.observation_space = gym.spaces.Dict(
            {
                "gray": gym.spaces.Box(0, 255, (IMAGE_HEIGHT, IMAGE_WIDTH, 1), np.uint8),
                "depth": gym.spaces.Box(0, 255, (IMAGE_HEIGHT, IMAGE_WIDTH, 1), np.uint8),
                "proprio": gym.spaces.Box(-np.inf, np.inf, (5,), np.float32),
            }
        )
        high = np.array(
            [self.config.max_linear_speed] * 3
            + [self.config.max_angular_speed] * 3
            + [1.0, self.config.finger_force_limit],
            np.float32,
        )
        low = -high
        low[6:] = 0.0
        self.action_space = gym.spaces.Box(low, high, dtype=np.float32)
        self._client = bullet_client.BulletClient(connection_mode=pb.DIRECT)
        self._substeps = self.config.sim_hz // self.config.control_hz
        self._rng = np.random.default_rng(0)
        self.layout: EpisodeLayout | None = None

    # ------------------------------------------------------------------ set-up
    def _build_scene(self, layout: EpisodeLayout) -> None:
        c = self._client
        c.resetSimulation()
        c.setGravity(0, 0, -9.81)
        c.setPhysicsEngineParameter(fixedTimeStep=1.0 / self.config.sim_hz, numSolverIterations=80)
        soil_shape = c.createCollisionShape(pb.GEOM_BOX, halfExtents=[SOIL_HALF_SIZE, SOIL_HALF_SIZE, 0.01])
        # Flat collision box (top face at z = 0), lumpy visual relief (see soil_relief_mesh).
        soil_visual = c.createVisualShape(pb.GEOM_MESH, visualFramePosition=[0, 0, 0.01], **soil_relief_mesh())
        self.soil = c.createMultiBody(0, soil_shape, soil_visual, basePosition=[0, 0, -0.01])
        c.changeVisualShape(self.soil, -1, textureUniqueId=c.loadTexture(soil_texture_path()), rgbaColor=[1, 1, 1, 1])
        self.mushroom_params = layout.mushroom
        self.mushroom = self._load_mushroom(rooted=True, position=[*layout.mushroom_xy, 0.0])
        self.rooted = True
        self.hand = c.loadURDF(
            panda_hand.hand_urdf_path(self.config.finger_friction),
            basePosition=layout.start_pos.tolist(),
            baseOrientation=self._hand_quat(layout.start_yaw),
        )
        self.hand_constraint = c.createConstraint(
            self.hand,
            -1,
            -1,
            -1,
            pb.JOINT_FIXED,
            jointAxis=[0, 0, 0],
            parentFramePosition=[0, 0, 0],
            childFramePosition=layout.start_pos.tolist(),
            childFrameOrientation=self._hand_quat(layout.start_yaw),
        )
        c.changeConstraint(self.hand_constraint, maxForce=200)
        for joint in (0, 1):
            c.resetJointState(self.hand, joint, panda_hand.FINGER_TRAVEL)
        self.target_pos = layout.start_pos.astype(float).copy()
        self.target_quat = np.array(self._hand_quat(layout.start_yaw))
        self.peak_stress = 0.0
        self.detach_step: int | None = None

    def _hand_quat(self, yaw: float):
        return self._client.multiplyTransforms([0, 0, 0], pb.getQuaternionFromEuler([0, 0, yaw]), [0, 0, 0], DOWN)[1]

    def _load_mushroom(self, rooted: bool, position, orientation=(0, 0, 0, 1)) -> int:
        return load_mushroom(self._client, self.mushroom_params, rooted, position, orientation, soil=self.soil)

    # ------------------------------------------------------------------ physics
    def _apply_root_spring(self) -> None:
        """Spring-damper torques and force on the four root DOFs; check for failure."""
        loads = apply_root_spring(self._client, self.mushroom, self.mushroom_params)
        self.last_loads = loads
        self.peak_stress = max(self.peak_stress, loads.sigma_vm)
        if loads.sigma_vm > self.mushroom_params.yield_stress:
            self._outroot()

    def _outroot(self) -> None:
        """Replace the rooted mushroom by a free body with the same pose and velocity."""
        self.mushroom = outroot(self._client, self.mushroom, self.mushroom_params)
        self.rooted = False
        self.detach_step = self.steps

    def _drive_hand(self, action: np.ndarray) -> None:
        cfg, c, dt = self.config, self._client, 1.0 / self.config.control_hz
        lin = np.clip(action[:3], -cfg.max_linear_speed, cfg.max_linear_speed)
        ang = np.clip(action[3:6], -cfg.max_angular_speed, cfg.max_angular_speed)
        self.target_pos = self.target_pos + lin * dt
        self.target_pos[2] = max(self.target_pos[2], panda_hand.GRASP_POINT_Z - 0.01)  # fingers stop at the soil
        spin = _rotvec_to_quat(ang * dt)
        self.target_quat = np.array(c.multiplyTransforms([0, 0, 0], spin, [0, 0, 0], self.target_quat.tolist())[1])
        c.changeConstraint(self.hand_constraint, self.target_pos.tolist(), self.target_quat.tolist(), maxForce=200)
        closing = action[6] > cfg.close_threshold
        force = float(np.clip(action[7], 0.0, cfg.finger_force_limit))
        for joint in (0, 1):
            if closing:
                # A stalled velocity motor pushes with exactly its force limit: the squeeze.
                c.setJointMotorControl2(self.hand, joint, pb.VELOCITY_CONTROL, targetVelocity=-0.1, force=force)
            else:
                c.setJointMotorControl2(
                    self.hand,
                    joint,
                    pb.POSITION_CONTROL,
                    targetPosition=panda_hand.FINGER_TRAVEL,
                    force=10.0,
                    maxVelocity=0.2,
                )

    # ------------------------------------------------------------------ sensing
    def finger_force(self) -> float:
        """Squeezing force (N): the fingers' contact forces on the mushroom along their closing
        axis, averaged over the two fingers.  Pressing down on the cap is not squeezing."""
        _, quat = self._client.getBasePositionAndOrientation(self.hand)
        closing_axis = np.asarray(pb.getMatrixFromQuaternion(quat)).reshape(3, 3)[:, 1]
        total = 0.0
        for finger in (0, 1):
            for contact in self._client.getContactPoints(self.hand, self.mushroom, linkIndexA=finger):
                total += contact[9] * abs(float(np.dot(contact[7], closing_axis)))
        return 0.5 * total

    def hand_pose(self) -> tuple[np.ndarray, float]:
        pos, quat = self._client.getBasePositionAndOrientation(self.hand)
        return np.asarray(pos), quat_yaw(quat)

    def mushroom_pose(self) -> tuple[np.ndarray, float]:
        """Position (centre of mass) and yaw of the mushroom body."""
        if self.rooted:
            pos, quat = self._client.getLinkState(self.mushroom, 1)[0:2]
        else:
            pos, quat = self._client.getBasePositionAndOrientation(self.mushroom)
        rot = np.asarray(pb.getMatrixFromQuaternion(quat)).reshape(3, 3)
        return np.asarray(pos), math.atan2(rot[1, 0], rot[0, 0])

    def held(self) -> bool:
        return any(self._client.getContactPoints(self.hand, self.mushroom, linkIndexA=f) for f in (0, 1))

    def _camera_view(self) -> list[float]:
        cam, c = self.layout.camera, self._client
        pos, quat = c.getBasePositionAndOrientation(self.hand)
        eye_local = [cam.offset_x * cam.distance_scale, 0.0, cam.offset_z * cam.distance_scale]
        # Look direction in the hand frame: along +z (the fingers), tilted towards -x, turned by yaw.
        look_local = [
            -math.sin(cam.pitch) * math.cos(cam.yaw),
            -math.sin(cam.pitch) * math.sin(cam.yaw),
            math.cos(cam.pitch),
        ]
        eye = np.asarray(c.multiplyTransforms(pos, quat, eye_local, [0, 0, 0, 1])[0])
        rot = np.asarray(pb.getMatrixFromQuaternion(quat)).reshape(3, 3)
        look = rot @ np.asarray(look_local)
        up = rot @ np.array([1.0, 0.0, 0.0])  # image "up" points away from the fingers' side
        return c.computeViewMatrix(eye.tolist(), (eye + look).tolist(), up.tolist())

    def _render(self) -> tuple[np.ndarray, np.ndarray]:
        """Grayscale and noisy depth, uint8 (H, W, 1): channel last, as robomimic stores images."""
        cam = self.layout.camera
        if not self.render_images:
            blank = np.zeros((IMAGE_HEIGHT, IMAGE_WIDTH, 1), np.uint8)
            return blank, blank
        _, _, rgb, zbuf, _ = self._client.getCameraImage(
            IMAGE_WIDTH,
            IMAGE_HEIGHT,
            self._camera_view(),
            projection_matrix(cam, IMAGE_WIDTH, IMAGE_HEIGHT),
            renderer=pb.ER_TINY_RENDERER,
            flags=pb.ER_NO_SEGMENTATION_MASK,
        )
        rgb = np.asarray(rgb, np.uint8).reshape(IMAGE_HEIGHT, IMAGE_WIDTH, 4)[:, :, :3]
        gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
        zbuf = np.asarray(zbuf, np.float32).reshape(IMAGE_HEIGHT, IMAGE_WIDTH)
        depth_m = cam.far * cam.near / (cam.far - (cam.far - cam.near) * zbuf)
        depth = noisy_depth(depth_m, cam.depth_range, self._rng, self.config.depth_noise_std, self.config.depth_dropout)
        return gray[:, :, None], (depth * 255.0 + 0.5).astype(np.uint8)[:, :, None]

    def _observation(self) -> dict:
        gray, depth = self._render()
        pos, yaw = self.hand_pose()
        proprio = np.array([*pos, yaw, self.finger_force()], np.float32)
        return {"gray": gray, "depth": depth, "proprio": proprio}

    def state(self) -> dict:
        """Privileged state: what the scripted expert and the figures use."""
        pos, yaw = self.hand_pose()
        mpos, myaw = self.mushroom_pose()
        fingers = [self._client.getJointState(self.hand, j)[0] for j in (0, 1)]
        return {
            "ee_pos": pos,
            "ee_yaw": yaw,
            "finger_force": self.finger_force(),
            "finger_opening": float(sum(fingers)),
            "mushroom_pos": mpos,
            "mushroom_yaw": myaw,
            "rooted": self.rooted,
            "stress": float(self.last_loads.sigma_vm),
            "peak_stress": self.peak_stress,
            "params": self.mushroom_params,
        }

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._rng = np.random.default_rng(seed) if seed is not None else self.np_random
        if options and "rng" in options:
            self._rng = options["rng"]
        self.layout = sample_layout(self.config, self._rng)
        self._build_scene(self.layout)
        self.steps = 0
        # Let the hand settle into its constraint and the spring into equilibrium.
        for _ in range(self._substeps):
            self._apply_root_spring()
            self._client.stepSimulation()
        self.start_height = self.mushroom_pose()[0][2]
        return self._observation(), {"state": self.state()}

    def step(self, action):
        action = np.asarray(action, np.float64).reshape(ACTION_DIM)
        self._drive_hand(action)
        for _ in range(self._substeps):
            if self.rooted:
                self._apply_root_spring()
            self._client.stepSimulation()
        self.steps += 1
        success = self.is_success()
        terminated = success
        truncated = self.steps >= self.config.max_steps
        obs = self._observation()
        return obs, float(success), terminated, truncated, {"state": self.state(), "success": success}

    def is_success(self) -> bool:
        """Outrooted, lifted `lift_height` above where it stood, and still in the fingers."""
        if self.rooted:
            return False
        return self.mushroom_pose()[0][2] - self.start_height >= self.config.lift_height and self.held()

    def close(self) -> None:
        try:
            self._client.disconnect()
        except pb.error:
            pass
