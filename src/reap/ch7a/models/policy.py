"""Chapter 7a's four pipelines: BeT or Diffusion Policy behind ResNet18 or the RepL module.

The observation is what the thesis feeds (and robomimic's image datasets hold): the
agentview and eye-in-hand images and the proprioception (end-effector position and
quaternion, gripper fingers), over two consecutive frames.  Each camera has its own
encoder, as in robomimic and diffusion_policy; their features and the normalised
proprioception are concatenated per frame and read by the head
(``reap.core.nn.heads``): BeT predicts the next action, Diffusion Policy a 16-step chunk of
which 8 are executed.

A pipeline is a spec, not a class::

    encoder: {type: resnet18, norm: batch | group}     BeT, DP (diffusion_policy: GroupNorm; the CPU profiles: BatchNorm)
           | {type: repl, layers: 4, slots: 4, ...}    ModifiedBeT, ModifiedDP (reap.core.nn.repl)
    head:    {type: bet, window: 2, ...} | {type: diffusion, obs_horizon: 2, pred_horizon: 16, action_steps: 8, ...}

Actions are robomimic's OSC deltas in [-1, 1]; they are standardised for the head with
statistics of the training data and mapped back at inference.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from reap.core.nn.heads import build_head
from reap.core.nn.policy import StandardisedPolicy
from reap.core.nn.repl import RePLModule
from reap.core.nn.resnet import ResNet18Encoder

CAMERA_KEYS = ("agentview_image", "robot0_eye_in_hand_image")
PROPRIO_KEYS = ("robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos")
PROPRIO_DIM = 3 + 4 + 2
ACTION_DIM = 7


def build_encoder(spec: dict, image_size: int) -> nn.Module:
    kw = {k: v for k, v in spec.items() if k != "type"}
    if spec["type"] == "resnet18":
        return ResNet18Encoder(**kw)
    if spec["type"] == "repl":
        return RePLModule(image_size=image_size, **kw)
    raise ValueError(f"unknown chapter-7a encoder {spec['type']!r} (resnet18 or repl)")


class Ch7aPolicy(StandardisedPolicy):
    def __init__(self, spec: dict, image_size: int, seed: int = 0):
        super().__init__()
        self.spec, self.image_size = spec, int(image_size)
        self.encoders = nn.ModuleDict({cam: build_encoder(spec["encoder"], image_size) for cam in CAMERA_KEYS})
        in_dim = sum(enc.out_features for enc in self.encoders.values()) + PROPRIO_DIM
        self.head = build_head(spec["head"], in_dim, ACTION_DIM, seed=seed)
        self.register_statistics(ACTION_DIM, PROPRIO_DIM)

    def seed_mesh(self, seed: int) -> None:
        """Seed the tie-breaking noise of every RepL encoder (each camera its own stream)."""
        for i, enc in enumerate(self.encoders.values()):
            if isinstance(enc, RePLModule):
                enc.generator = torch.Generator().manual_seed(int(seed) * 2 + i)

    def embed(self, images: dict, proprio: torch.Tensor) -> torch.Tensor:
        """(B, T, D) head inputs from images {camera: (B, T, 3, H, W) in [0, 1]} and raw proprio (B, T, 9)."""
        b, t = proprio.shape[:2]
        parts = [self.encoders[cam](images[cam].flatten(0, 1)).view(b, t, -1) for cam in CAMERA_KEYS]
        parts.append(self.normalise_proprio(proprio))
        return torch.cat(parts, dim=-1)

    def embed_batch(self, batch: dict) -> torch.Tensor:
        return self.embed(batch["images"], batch["proprio"])

    @torch.no_grad()
    def act(self, images: dict, proprio: np.ndarray, generator: torch.Generator | None = None) -> np.ndarray:
        """(exec_horizon, 7) raw actions from the last frames: images {camera: (T, H, W, 3) uint8}, proprio (T, 9)."""
        frames = {
            cam: torch.from_numpy(np.ascontiguousarray(images[cam])).permute(0, 3, 1, 2).float().div(255.0)[None]
            for cam in CAMERA_KEYS
        }
        emb = self.embed(frames, torch.as_tensor(np.asarray(proprio), dtype=torch.float32)[None])
        actions = self.head.predict(emb, generator=generator)[0]
        return (actions * self.action_std + self.action_mean).clamp(-1.0, 1.0).numpy()
