"""Chapter 6's bundles: the gantry's target-position models (vq-rec, vq-norec, cnn-c2f)
with the servo law of Eq. 6.4 that turns their prediction into a velocity.

The network reads the last frames of the in-palm camera and the gripper's height and
returns the grasp point relative to the gripper (m, gripper frame).  The runner applies
Eq. 6.4 to it (the manifest's ``controller``: gain, 1 mm stopping distance, the motors'
saturation) and returns ``(v_x, v_y, v_z, servo_done)`` in the gripper frame; once
``servo_done`` is 1 the robot side runs its grasp, twist and lift.  The simulated gantry
(``reap.bundle.sim_robot.SimulatedGantry``) replays the expert's manipulation segment
there, as chapter 6's evaluation does, so a bundle is scored on the same trials.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import torch
from torch import nn

from reap.bundle.adapters.base import Adapter, BundleExportError, pinhole_intrinsics, standardisation
from reap.bundle.sim_robot import SimulatedGantry
from reap.ch6 import gripper as gg
from reap.ch6.data import load_expert_demo
from reap.ch6.env import IMAGE_HEIGHT, IMAGE_WIDTH, GantryPickConfig, GantryPickEnv
from reap.ch6.evaluate import latency_ms as predictor_latency_ms
from reap.ch6.models.builder import load_checkpoint, model_from_checkpoint
from reap.ch6.predictors import PRINCIPAL_POINT, ModelPredictor
from reap.ch6.servoing import DELTA, K_P, ObservationHistory, evaluation_trials, servo_velocity

SERVO_MODELS = ("vq", "cnn")  # the detector of yolo-vs is a different controller


class Ch6Graph(nn.Module):
    """(frames (1, T, 3, H, W) in [0, 1], heights (1, T, 1) m) -> the grasp point (1, 1, 3) m
    relative to the gripper: ``ServoModel.predict_batch``."""

    def __init__(self, model):
        super().__init__()
        self.model = model

    def forward(self, frames: torch.Tensor, proprio: torch.Tensor) -> torch.Tensor:
        return self.model.forward_batch(frames, proprio[..., 0])["pred"][:, None] * self.model.target_scale


class ServoController:
    """The eager policy as chapter 6's evaluation runs it (``servoing.servo_rollout``): the
    model on the padded history, then Eq. 6.4, as one command per control step."""

    def __init__(self, model, max_speed: float):
        self.predictor = ModelPredictor(model)
        self.max_speed = float(max_speed)
        self.reset()

    def reset(self) -> None:
        self.history = ObservationHistory(self.predictor.history)

    def __call__(self, obs: dict) -> np.ndarray:
        self.history.push(obs)
        prediction = self.predictor(*self.history.arrays())
        velocity, stop = servo_velocity(prediction, K_P, DELTA, self.max_speed)
        return np.asarray([*velocity, float(stop)], np.float32)


class Ch6Adapter(Adapter):
    chapter = "ch6"
    trained_on = "conical-spiral servoing trajectories (frames, height, grasp point)"
    input_names = ("frames", "proprio")

    def load(self, model_path):
        ckpt = load_checkpoint(model_path)
        return model_from_checkpoint(ckpt), ckpt.get("meta") or {}

    def check(self, model) -> None:
        if model.spec["kind"] not in SERVO_MODELS:
            raise BundleExportError(
                f"{model.name}: a {model.spec['kind']!r} model; chapter 6's bundles hold the target-position "
                f"models ({', '.join(SERVO_MODELS)}) that Eq. 6.4 servos on"
            )

    def graph(self, model) -> nn.Module:
        return Ch6Graph(model).eval()

    def example_inputs(self, model):
        g = torch.Generator().manual_seed(0)
        frames = torch.rand((1, model.history, *model.image_shape), generator=g)
        return frames, 0.05 + 0.1 * torch.rand((1, model.history, 1), generator=g)

    def spec(self, model) -> dict:
        config = GantryPickConfig()
        cam = config.camera
        t = model.history
        return {
            "control_hz": float(config.control_hz),
            "inputs": {
                "frames": {"shape": [1, t, *model.image_shape], "dtype": "float32", "layout": "N T C H W",
                           "range": [0.0, 1.0]},
                "proprio": {"shape": [1, t, 1], "dtype": "float32", "note": "the gripper's height z, m"},
            },
            "outputs": {"actions": {"shape": [1, 1, 3], "dtype": "float32",
                                    "note": "the grasp point relative to the gripper, m, gripper frame; "
                                            "the runner's servo law turns it into the command"}},
            "standardisation": standardisation(target_scale_m=[model.target_scale], z_scale_m=[model.z_scale]),
            "controller": {
                "type": "servo",
                "law": "Eq. 6.4: v = k_p g, until |g| < delta; a velocity beyond max_speed on any axis is "
                       "scaled down as a whole",
                "k_p": K_P, "delta_m": DELTA, "max_speed_m_s": config.max_speed,
            },
            "observation": {
                "horizon": t,
                "image": {"key": "rgb", "shape": [IMAGE_HEIGHT, IMAGE_WIDTH, 3], "dtype": "uint8", "colour": "RGB",
                          "camera": "in-palm, on the palm axis, looking straight down; image up = gripper +x",
                          "intrinsics": {**pinhole_intrinsics(cam.fov_deg, IMAGE_WIDTH, IMAGE_HEIGHT),
                                         "near_m": cam.near, "far_m": cam.far,
                                         "principal_point_measured_px": list(PRINCIPAL_POINT)},
                          "mount": {"below_palm_m": cam.below_palm, "palm_above_tcp_m": gg.PALM_ABOVE_TCP}},
                "proprio": {"keys": ["z"], "features": ["z"], "dim": 1,
                            "from": {"z": "TCP height above the casing soil (m)"}},
                "readings": ["rgb", "z"],
            },
            "action": {
                "names": ["v_x", "v_y", "v_z", "servo_done"],
                "units": ["m/s", "m/s", "m/s", "flag (1: servoing ended; grasp, twist and lift)"],
                "frames": "velocities in the gripper's frame (the driver rotates them by its yaw); no twist while "
                          "servoing",
                "low": [-config.max_speed] * 3 + [0.0],
                "high": [config.max_speed] * 3 + [1.0],
                "close_threshold": 0.5,
                "exec_horizon": 1,
            },
            "robot": "the three-axis gantry with a yaw joint and the soft pneumatic gripper (no driver yet: "
                     "README says what one must implement)",
        }  # fmt: skip

    def eager_controller(self, model):
        return ServoController(model, GantryPickConfig().max_speed)

    def robots(self, eval_record: Mapping, trials: int, max_seconds: float | None = None):
        segment = load_expert_demo(eval_record["demo"])["segment"]
        seconds = float(eval_record["max_servo_seconds"] if max_seconds is None else max_seconds)
        env = GantryPickEnv()
        try:
            for trial in evaluation_trials(int(eval_record["eval_seed"]), trials):
                yield SimulatedGantry(env, segment, seconds, rng=trial.rng, n_mushrooms=trial.n_mushrooms)
        finally:
            env.close()

    def evaluation(self, eval_record: Mapping) -> dict:
        return {
            "environment": "simulation (reap.ch6.env, PyBullet): servoing, then the expert's grasp replayed",
            "eval_seed": int(eval_record["eval_seed"]),
            "max_seconds": float(eval_record["max_servo_seconds"]),
            "inference_ms_batch1_eager": eval_record.get("inference_ms_batch1"),
        }

    def eager_latency_ms(self, model) -> float:
        return predictor_latency_ms(ModelPredictor(model), repeats=50, history=model.history)
