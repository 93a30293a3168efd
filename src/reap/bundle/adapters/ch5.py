"""Chapter 5's bundles: the xArm6 policies with a deterministic (dense) head.

Sampling heads (BeT's bins, Diffusion Policy's denoising loop) would need the runner to draw
noise and loop over an exported denoiser; they are refused rather than exported with
behaviour the runner would not reproduce.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import torch
from torch import nn

from reap.bundle.adapters.base import Adapter, BundleExportError, pinhole_intrinsics, standardisation
from reap.bundle.sim_robot import SimulatedRobot
from reap.ch5.evaluate import AgentPolicy
from reap.ch5.models.builder import load_checkpoint, policy_from_checkpoint
from reap.ch5.models.policy import Ch5Policy, RolloutAgent, inference_latency_ms
from reap.ch5.rollout import EVAL_CONTROL_HZ, evaluation_trials
from reap.sims.xarm.pick import IMAGE_HEIGHT, IMAGE_WIDTH, XArmPickConfig, XArmPickEnv
from reap.sims.xarm.proprio import PROPRIO_FEATURES

DETERMINISTIC_HEADS = ("dense",)
FEATURE_NAMES = {"z": ["z"], "yaw": ["sin(yaw)", "cos(yaw)"], "grip": ["grip"]}


class Ch5Graph(nn.Module):
    """(frames (1, T, 3, H, W) in [0, 1], raw proprio features (1, T, P)) -> actions (1, H_a, A)
    in robot units: the whole of ``Ch5Policy.act`` but the history and the uint8 scaling."""

    def __init__(self, policy: Ch5Policy):
        super().__init__()
        self.policy = policy

    def forward(self, frames: torch.Tensor, proprio: torch.Tensor) -> torch.Tensor:
        b, t = frames.shape[0], frames.shape[1]
        emb = self.policy.encode(frames.reshape(b * t, *frames.shape[2:]))[0].reshape(b, t, -1)
        emb = self.policy._with_proprio(emb, proprio if self.policy.proprio_dim else None)
        actions = self.policy.head.predict(emb)
        return actions * self.policy.action_std + self.policy.action_mean


class Ch5Adapter(Adapter):
    chapter = "ch5"
    input_names = ("frames", "proprio")

    def load(self, model_path):
        ckpt = load_checkpoint(model_path)
        return policy_from_checkpoint(ckpt), ckpt.get("meta") or {}

    def check(self, policy: Ch5Policy) -> None:
        head = policy.spec["head"]["type"]
        if head not in DETERMINISTIC_HEADS:
            raise BundleExportError(
                f"{policy.name}: a {head!r} head samples its actions; bundles support the deterministic "
                f"heads {DETERMINISTIC_HEADS} (the runner would not reproduce the sampling)"
            )

    def graph(self, policy: Ch5Policy) -> nn.Module:
        return Ch5Graph(policy).eval()

    def example_inputs(self, policy: Ch5Policy):
        g = torch.Generator().manual_seed(0)
        frames = torch.rand((1, policy.obs_horizon, *policy.image_shape), generator=g)
        proprio = torch.rand((1, policy.obs_horizon, policy.proprio_dim), generator=g)
        return frames, proprio

    def spec(self, policy: Ch5Policy) -> dict:
        config = XArmPickConfig()
        cam = config.camera
        t = policy.obs_horizon
        return {
            "control_hz": EVAL_CONTROL_HZ,
            "inputs": {
                "frames": {"shape": [1, t, *policy.image_shape], "dtype": "float32", "layout": "N T C H W",
                           "range": [0.0, 1.0]},
                "proprio": {"shape": [1, t, policy.proprio_dim], "dtype": "float32",
                            "note": "raw features; standardised inside the graph"},
            },
            "outputs": {"actions": {"shape": [1, policy.action_horizon, policy.action_dim], "dtype": "float32",
                                    "note": "robot units; de-standardised inside the graph"}},
            "standardisation": standardisation(
                proprio_mean=policy.proprio_mean, proprio_std=policy.proprio_std,
                action_mean=policy.action_mean, action_std=policy.action_std,
            ),
            "observation": {
                "horizon": t,
                "image": {"key": "rgb", "shape": [IMAGE_HEIGHT, IMAGE_WIDTH, 3], "dtype": "uint8", "colour": "RGB",
                          "camera": "eye-in-hand",
                          "intrinsics": {**pinhole_intrinsics(cam.fov_deg, IMAGE_WIDTH, IMAGE_HEIGHT),
                                         "near_m": cam.near, "far_m": cam.far},
                          "mount": {"offset_x_m": cam.offset_x, "offset_z_m": cam.offset_z,
                                    "pitch_deg": math.degrees(cam.pitch)}},
                "proprio": {
                    "keys": list(policy.proprio_keys),
                    "features": [n for k in policy.proprio_keys for n in FEATURE_NAMES[k]],
                    "dim": sum(PROPRIO_FEATURES[k] for k in policy.proprio_keys),
                    "from": {"ee_pos": "TCP position (m), z above the table", "ee_yaw": "gripper yaw (rad)",
                             "grip": "pad opening, 1 open .. 0 shut"},
                },
                "readings": ["rgb", "ee_pos", "ee_yaw", "grip"],
            },
            "action": {
                "names": ["v_x", "v_y", "v_z", "omega_yaw", "close"],
                "units": ["m/s", "m/s", "m/s", "rad/s", "trigger (closed above close_threshold)"],
                "frames": "v_x, v_y in the gripper's own frame (its yaw); v_z vertical; roll and pitch held at 0",
                "low": [-config.max_linear_speed] * 3 + [-config.max_yaw_rate, 0.0],
                "high": [config.max_linear_speed] * 3 + [config.max_yaw_rate, 1.0],
                "close_threshold": config.close_threshold,
                "exec_horizon": policy.exec_horizon,
            },
            "robot": "xArm6 with a two-finger gripper and an eye-in-hand camera (xarm_driver.py)",
        }  # fmt: skip

    def eager_controller(self, policy: Ch5Policy):
        return AgentPolicy(RolloutAgent(policy))

    def robots(self, eval_record: Mapping, trials: int, max_seconds: float | None = None):
        seconds = float(eval_record["max_seconds"] if max_seconds is None else max_seconds)
        env = XArmPickEnv(XArmPickConfig(max_seconds=seconds))
        try:
            for trial in evaluation_trials(int(eval_record["eval_seed"]), trials):
                yield SimulatedRobot(env, mockup_id=trial.mockup_id, control_hz=EVAL_CONTROL_HZ, rng=trial.rng)
        finally:
            env.close()

    def evaluation(self, eval_record: Mapping) -> dict:
        return {
            "environment": "simulation (reap.sims.xarm.pick, PyBullet)",
            "eval_seed": int(eval_record["eval_seed"]),
            "max_seconds": float(eval_record["max_seconds"]),
            "inference_ms_batch1_eager": eval_record.get("inference_ms_batch1"),
        }

    def eager_latency_ms(self, policy: Ch5Policy) -> float:
        return inference_latency_ms(policy, repeats=50)
