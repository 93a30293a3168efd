"""Chapter 4's bundles: the VAE + MLP agents of the floating Panda hand (one image in, one
8-D command out; the VAE's mean embedding, so deterministic)."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import torch
from torch import nn

from reap.bundle.adapters.base import Adapter, BundleExportError, pinhole_intrinsics, standardisation
from reap.bundle.sim_robot import SimulatedRobot
from reap.ch4.env import IMAGE_HEIGHT, IMAGE_WIDTH, EnvConfig, MushroomPickEnv
from reap.ch4.models.vae_bc import Policy, load_checkpoint
from reap.core.benchmark import latency_ms
from reap.core.rollout import shared_episode_rngs

LATENCY_SECONDS = 1.0  # of timed calls per latency figure


class Ch4Graph(nn.Module):
    """frames (1, 1, C, H, W) in [0, 1] -> actions (1, 1, 8) in robot units: ``Policy.act``."""

    def __init__(self, policy: Policy):
        super().__init__()
        self.model = policy.model
        self.register_buffer("action_mean", policy.action_mean.clone())
        self.register_buffer("action_std", policy.action_std.clone())

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        return (self.model(frames[:, 0]) * self.action_std + self.action_mean)[:, None]


class Ch4Adapter(Adapter):
    chapter = "ch4"
    trained_on = "scripted-expert and Ornstein–Uhlenbeck random trajectories (its variant's mix)"
    input_names = ("frames",)

    def load(self, model_path):
        ckpt = load_checkpoint(model_path)
        return Policy.from_checkpoint(ckpt), ckpt.get("meta") or {}

    def graph(self, policy: Policy) -> nn.Module:
        return Ch4Graph(policy).eval()

    def example_inputs(self, policy: Policy):
        return (torch.rand((1, 1, *policy.image_shape), generator=torch.Generator().manual_seed(0)),)

    def spec(self, policy: Policy) -> dict:
        config = EnvConfig()
        cam = config.camera
        channels = policy.image_shape[0]
        image = {
            "gray": "grayscale (luma) of the RGB image",
            "depth": "depth with edge-located noise, 0 .. depth_range",
        }
        return {
            "control_hz": float(config.control_hz),
            "inputs": {"frames": {"shape": [1, 1, *policy.image_shape], "dtype": "float32", "layout": "N T C H W",
                                  "range": [0.0, 1.0]}},
            "outputs": {"actions": {"shape": [1, 1, 8], "dtype": "float32",
                                    "note": "robot units; de-standardised inside the graph"}},
            "standardisation": standardisation(action_mean=policy.action_mean, action_std=policy.action_std),
            "observation": {
                "horizon": 1,
                "image": {"key": policy.obs_key, "shape": [IMAGE_HEIGHT, IMAGE_WIDTH, channels], "dtype": "uint8",
                          "colour": image[policy.obs_key], "camera": "eye-in-hand",
                          "depth_range_m": cam.depth_range if policy.obs_key == "depth" else None,
                          "intrinsics": {**pinhole_intrinsics(cam.fov_deg, IMAGE_WIDTH, IMAGE_HEIGHT),
                                         "near_m": cam.near, "far_m": cam.far},
                          "mount": {"offset_x_m": cam.offset_x, "offset_z_m": cam.offset_z,
                                    "pitch_deg": math.degrees(cam.pitch)}},
                "proprio": {"keys": [], "features": [], "dim": 0},
                "readings": [policy.obs_key],
            },
            "action": {
                "names": ["v_x", "v_y", "v_z", "omega_x", "omega_y", "omega_z", "close", "finger_force"],
                "units": ["m/s", "m/s", "m/s", "rad/s", "rad/s", "rad/s", "trigger (closed above close_threshold)",
                          "N"],
                "frames": "linear and angular velocities of the hand in the world frame",
                "low": [-config.max_linear_speed] * 3 + [-config.max_angular_speed] * 3 + [0.0, 0.0],
                "high": [config.max_linear_speed] * 3 + [config.max_angular_speed] * 3
                + [1.0, config.finger_force_limit],
                "close_threshold": config.close_threshold,
                "exec_horizon": 1,
            },
            "robot": "a Franka Panda hand in task-space velocity control with an eye-in-hand camera (no driver yet)",
        }  # fmt: skip

    def eager_controller(self, policy: Policy):
        class Controller:
            def reset(self) -> None:
                pass

            def __call__(self, obs: dict) -> np.ndarray:
                return policy.act(obs[policy.obs_key])

        return Controller()

    def _max_steps(self, eval_record: Mapping) -> int:
        if "max_steps" not in eval_record:
            raise BundleExportError(
                f"{eval_record.get('variant')} seed {eval_record.get('seed')}: its eval.json predates the recorded "
                "max_steps; rerun its evaluation (snakemake --forcerun ch4_evaluate ch4_evaluate_round)"
            )
        return int(eval_record["max_steps"])

    def robots(self, eval_record: Mapping, trials: int, max_seconds: float | None = None):
        steps = self._max_steps(eval_record)
        if max_seconds is not None:
            steps = min(steps, max(1, round(max_seconds * EnvConfig().control_hz)))
        env = MushroomPickEnv(EnvConfig(randomisation=eval_record["randomisation"], max_steps=steps))
        try:
            for rng in shared_episode_rngs(int(eval_record["episode_seed"]), trials):
                yield SimulatedRobot(env, rng=rng)
        finally:
            env.close()

    def evaluation(self, eval_record: Mapping) -> dict:
        steps = self._max_steps(eval_record)
        return {
            "environment": f"simulation (reap.ch4.env, PyBullet), {eval_record['randomisation']} randomisation",
            "eval_seed": int(eval_record["episode_seed"]),
            "max_seconds": steps / float(EnvConfig().control_hz),
            "inference_ms_batch1_eager": eval_record.get("inference_ms_mean"),
        }

    def eager_latency_ms(self, policy: Policy) -> float:
        c, h, w = policy.image_shape
        image = np.random.default_rng(0).integers(0, 256, (h, w, c), dtype=np.uint8)
        return latency_ms(lambda: policy.act(image), LATENCY_SECONDS, warmup=5)["median"]
