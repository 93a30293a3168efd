"""Predictors for the chapter-6 servo loop: (frame history, z history) -> target position (3,) m.

Each plugs into reap.ch6.servoing.servo_rollout / run_trials, which apply Eq. 6.4
with the 1 mm stopping rule to whatever the predictor returns.

* `ModelPredictor`: a trained vq-rec / vq-norec / cnn-c2f model (reap.ch6.models); the
  LSTM models read the last 5 frames and z readings, cnn-c2f the last one.
* `StraightDown` and `ClusterCentre`, the image-free baselines of Table 6.2: how much of
  the success the models earn.  Both read only the gantry's own position (its encoders)
  and aim at the nominal grasp height (the cap's widest circle of the 40 mm mushroom):
  straight down from where servoing starts, or at the centre of the cluster's caps as they
  stand at the start (the centroid a reader could mark in the first frame; which of them
  is the target is not used).
* `DetectorServo` (yolo-vs): the controller of the thesis's detector baseline, which moves
  the gripper "to minimize the error between the centre of the image and the center of
  the bounding box of the mushroom closer to the centre of the image".  It has no
  notion of the mushroom's size: the height is judged from the box's apparent size as if
  every cap had the nominal diameter (40 mm, the middle of the 30-50 mm range), so a
  large cap looks near and the gripper stops too high, a small one looks far and it
  goes too low; the thesis attributes yolo-vs's failures to exactly this.  Pinhole
  geometry of the in-palm camera turns the box into a target position in the gripper
  frame (image up = gripper +x, image right = gripper -y):

      d      = f * D_nominal / max(box w, box h)       camera-to-cap distance, m
      g_x    = -(v - c_y) / f * d,   g_y = -(u - c_x) / f * d
      g_z    = -(d - d_grasp)                           d_grasp: camera height over the TCP

  with f the focal length in pixels (from the camera's field of view) and (c_x, c_y)
  the principal point.  The z reading is not used.  When nothing is detected it rises
  (20 mm) if it has never seen a box, and otherwise holds still, which ends servoing
  under the 1 mm rule: a box lost at close range (the cap filling the view, the
  fingers around it) means the gripper is there.  Repeating the last target instead
  was measured to run the gripper away open loop.
"""

from __future__ import annotations

import math

import numpy as np

from reap.ch6 import gripper as gg
from reap.ch6.clusters import CH6_MUSHROOM, grasp_height
from reap.ch6.env import IMAGE_HEIGHT, IMAGE_WIDTH, GantryCameraConfig
from reap.ch6.servoing import yaw_rotation

NOMINAL_CAP_DIAMETER = 0.040  # m, the middle of §6.3's 30-50 mm
# Principal point measured on renders of a cap straight below the camera (pybullet's
# rasteriser puts it half a pixel right of and above the image centre).
PRINCIPAL_POINT = (IMAGE_WIDTH / 2 + 0.5, IMAGE_HEIGHT / 2 - 0.5)
SEARCH_RISE = 0.020  # m


class ModelPredictor:
    def __init__(self, model):
        self.model = model.eval()
        self.history = int(model.history)

    def reset(self) -> None:
        pass

    def __call__(self, images: np.ndarray, z: np.ndarray) -> np.ndarray:
        return self.model.predict(images[-self.history :], z[-self.history :])


NOMINAL_GRASP_HEIGHT = grasp_height(CH6_MUSHROOM)  # m above the soil: the 40 mm cap's widest circle


class _FixedPointBaseline:
    """Servo to one world point fixed when the trial starts; it reads the gantry's position
    (its encoders), never the image.  ``aim(env)`` picks the point's x-y."""

    history = 1
    kind = "baseline"

    def __init__(self, env):
        self.env = env
        self.point: np.ndarray | None = None

    def aim(self, env) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def reset(self) -> None:
        self.point = np.array([*self.aim(self.env), NOMINAL_GRASP_HEIGHT])

    def __call__(self, images: np.ndarray, z: np.ndarray) -> np.ndarray:
        if self.point is None:
            self.reset()
        tcp, yaw = self.env.tcp_pose()
        return yaw_rotation(yaw).T @ (self.point - np.asarray(tcp, np.float64))  # world -> gripper frame


class StraightDown(_FixedPointBaseline):
    """Straight down from the start to the nominal grasp height."""

    name = "straight-down"

    def aim(self, env) -> np.ndarray:
        return np.asarray(env.tcp_pose()[0][:2], np.float64)


class ClusterCentre(_FixedPointBaseline):
    """To the centroid of the cluster's caps at the start, at the nominal grasp height."""

    name = "cluster-centre"

    def aim(self, env) -> np.ndarray:
        return np.mean([np.asarray(m.xy, np.float64) for m in env.layout.cluster.mushrooms], axis=0)


BASELINES = {cls.name: cls for cls in (StraightDown, ClusterCentre)}


def baseline_predictor(name: str, env):
    if name not in BASELINES:
        raise KeyError(f"unknown chapter-6 baseline {name!r}; known: {sorted(BASELINES)}")
    return BASELINES[name](env)


def focal_length_px(camera: GantryCameraConfig = GantryCameraConfig(), height: int = IMAGE_HEIGHT) -> float:
    return (height / 2) / math.tan(math.radians(camera.fov_deg) / 2)


def central_box(boxes: np.ndarray, centre=PRINCIPAL_POINT) -> np.ndarray | None:
    """The box whose centre is nearest the image centre (None when there is none)."""
    boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
    if not len(boxes):
        return None
    cx, cy = (boxes[:, 0] + boxes[:, 2]) / 2, (boxes[:, 1] + boxes[:, 3]) / 2
    return boxes[int(np.argmin(np.hypot(cx - centre[0], cy - centre[1])))]


def box_to_target(
    box,
    focal: float,
    camera: GantryCameraConfig = GantryCameraConfig(),
    diameter: float = NOMINAL_CAP_DIAMETER,
    centre=PRINCIPAL_POINT,
) -> np.ndarray:
    """The target position (gripper frame, m) a box implies for a cap of `diameter` (module docstring)."""
    x0, y0, x1, y1 = (float(v) for v in box)
    size = max(x1 - x0, y1 - y0, 1.0)
    d = focal * diameter / size
    u, v = (x0 + x1) / 2, (y0 + y1) / 2
    d_grasp = gg.PALM_ABOVE_TCP - camera.below_palm
    return np.array([-(v - centre[1]) / focal * d, -(u - centre[0]) / focal * d, -(d - d_grasp)])


class DetectorServo:
    """yolo-vs: detect, take the most central box, turn it into a target (module docstring)."""

    history = 1

    def __init__(
        self, detector, camera: GantryCameraConfig = GantryCameraConfig(), diameter: float = NOMINAL_CAP_DIAMETER
    ):
        self.detector = detector.eval()
        self.camera = camera
        self.diameter = float(diameter)
        self.focal = focal_length_px(camera)
        self.last: np.ndarray | None = None
        self.misses = 0

    def reset(self) -> None:
        self.last, self.misses = None, 0

    def __call__(self, images: np.ndarray, z: np.ndarray) -> np.ndarray:
        boxes, _ = self.detector.detect(np.asarray(images)[-1])
        box = central_box(boxes)
        if box is None:
            self.misses += 1
            return np.zeros(3) if self.last is not None else np.array([0.0, 0.0, SEARCH_RISE])
        self.last = box_to_target(box, self.focal, self.camera, self.diameter)
        return self.last.copy()


def make_predictor(model):
    """The predictor for a loaded chapter-6 model (detector -> DetectorServo)."""
    return DetectorServo(model) if model.spec["kind"] == "detector" else ModelPredictor(model)
