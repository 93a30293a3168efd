"""Chapter 7b's pipelines: Diffusion Policy told which mushroom to pick by the target pixel.

The observation is chapter 5's (the eye-in-hand image and the robot's z, yaw and gripper
opening, ``reap.sims.xarm.proprio``) over two frames, plus the tracked target pixel,
given in one of the thesis's three ways (§7.3, ``goal.mode``):

    drawn    a red cross painted on the image at the pixel
    coords   the pixel's normalised coordinates concatenated after the image embedding
    map      a fourth image channel, eq. 7.9's inverse distance map around the pixel

A pipeline is a spec::

    encoder: {type: resnet18, norm: group}                   DP (GroupNorm, as diffusion_policy)
           | {type: repl, slots: 3, layers: 4, resnet_norm: group}   ModifiedDP (three slots, as the thesis)
    frames:  camera | blank
    goal:    {mode: drawn | coords | map, alpha: 0.1, cross: 3}
    head:    {type: diffusion, obs_horizon: 2, pred_horizon: 16, action_steps: 8, ...}
    proprio: [z, yaw, grip]

``frames: blank`` is the thesis's "DP without frames": the encoder is given a black image
with the target drawn on it in white ("so that no information from the actual camera is
taken into account"), to show that the pixel alone does not suffice.

The goal is put into the frames by ``goal_frames`` from the raw uint8 images and the
tracked pixels, the same function for the training windows and the rollouts.  Actions
(chapter 5's 5-D velocities and close trigger) are standardised with the training data's
statistics and mapped back by ``act``.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from reap.ch7b.goal import RED, WHITE, draw_cross, normalised_pixel, with_distance_channel
from reap.core.nn.heads import build_head
from reap.core.nn.policy import StandardisedPolicy
from reap.core.nn.repl import RePLModule
from reap.core.nn.resnet import ResNet18Encoder
from reap.sims.xarm.pick import ACTION_DIM, IMAGE_HEIGHT, IMAGE_WIDTH
from reap.sims.xarm.proprio import check_proprio_keys, proprio_dim

GOAL_MODES = ("drawn", "coords", "map")
GOAL_DEFAULTS = {"alpha": 0.1, "cross": 3}
ENCODERS = ("resnet18", "repl")
FRAMES = ("camera", "blank")


def goal_spec(spec: dict) -> dict:
    goal = {**GOAL_DEFAULTS, **spec["goal"]}
    if goal["mode"] not in GOAL_MODES:
        raise ValueError(f"goal mode must be one of {GOAL_MODES}, got {goal['mode']!r}")
    return goal


def frames_source(spec: dict) -> str:
    frames = spec.get("frames", "camera")
    if frames not in FRAMES:
        raise ValueError(f"frames must be one of {FRAMES}, got {frames!r}")
    return frames


def image_channels(spec: dict) -> int:
    """3, or 4 with the distance-map channel."""
    return 4 if goal_spec(spec)["mode"] == "map" else 3


def goal_frames(rgb: np.ndarray, pixels: np.ndarray, spec: dict) -> np.ndarray:
    """uint8 frames (T, H, W, C) the encoder sees: ``rgb`` (T, H, W, 3) with each frame's target
    pixel (T, 2) drawn in or added as a channel, as the pipeline's goal mode says."""
    goal = goal_spec(spec)
    colour = RED
    if frames_source(spec) == "blank":
        rgb, colour = np.zeros_like(rgb), WHITE
    if goal["mode"] == "drawn":
        crosses = [draw_cross(f, p, size=int(goal["cross"]), colour=colour) for f, p in zip(rgb, pixels, strict=True)]
        return np.stack(crosses)
    if goal["mode"] == "map":
        return np.stack([with_distance_channel(f, p, float(goal["alpha"])) for f, p in zip(rgb, pixels, strict=True)])
    return np.asarray(rgb)


def build_encoder(spec: dict, image_shape: tuple[int, int], channels: int) -> nn.Module:
    kw = {k: v for k, v in spec.items() if k != "type"}
    if spec["type"] == "resnet18":
        return ResNet18Encoder(in_channels=channels, **kw)
    if spec["type"] == "repl":
        return RePLModule(image_size=image_shape, in_channels=channels, **kw)
    raise ValueError(f"unknown chapter-7b encoder {spec['type']!r} ({', '.join(ENCODERS)})")


class Ch7bPolicy(StandardisedPolicy):
    def __init__(self, spec: dict, image_shape: tuple[int, int] = (IMAGE_HEIGHT, IMAGE_WIDTH), seed: int = 0):
        super().__init__()
        self.spec, self.image_shape = spec, (int(image_shape[0]), int(image_shape[1]))
        self.goal, self.frames = goal_spec(spec), frames_source(spec)
        self.proprio_keys = check_proprio_keys(spec.get("proprio", ["z", "yaw", "grip"]))
        self.proprio_dim = proprio_dim(self.proprio_keys)
        self.channels = image_channels(spec)
        self.encoder = build_encoder(spec["encoder"], self.image_shape, self.channels)
        in_dim = self.encoder.out_features + (2 if self.goal["mode"] == "coords" else 0) + self.proprio_dim
        self.head = build_head(spec["head"], in_dim, ACTION_DIM, seed=seed)
        self.register_statistics(ACTION_DIM, self.proprio_dim)

    def seed_mesh(self, seed: int) -> None:
        """Seed the RepL encoder's tie-breaking noise (no-op for the others)."""
        if isinstance(self.encoder, RePLModule):
            self.encoder.generator = torch.Generator().manual_seed(int(seed))

    def embed(self, images: torch.Tensor, pixels: torch.Tensor, proprio: torch.Tensor) -> torch.Tensor:
        """(B, T, D) head inputs from frames (B, T, C, H, W) in [0, 1], normalised target
        pixels (B, T, 2) and raw proprioceptive features (B, T, P)."""
        b, t = proprio.shape[:2]
        parts = [self.encoder(images.flatten(0, 1)).view(b, t, -1)]
        if self.goal["mode"] == "coords":
            parts.append(pixels)
        parts.append(self.normalise_proprio(proprio))
        return torch.cat(parts, dim=-1)

    def embed_batch(self, batch: dict) -> torch.Tensor:
        return self.embed(batch["images"], batch["pixels"], batch["proprio"])

    def frames_tensor(self, rgb: np.ndarray, pixels: np.ndarray) -> torch.Tensor:
        """(T, C, H, W) float frames in [0, 1] with the goal put in."""
        frames = goal_frames(rgb, pixels, self.spec)
        return torch.from_numpy(np.ascontiguousarray(frames)).permute(0, 3, 1, 2).float().div(255.0)

    def pixel_features(self, pixels: np.ndarray) -> torch.Tensor:
        h, w = self.image_shape
        return torch.from_numpy(np.stack([normalised_pixel(p, w, h) for p in pixels]))

    @torch.no_grad()
    def act(self, rgb: np.ndarray, pixels: np.ndarray, proprio: np.ndarray, generator=None) -> np.ndarray:
        """(exec_horizon, 5) actions from the last frames: rgb (T, H, W, 3) uint8, tracked pixels
        (T, 2) in pixels, proprioceptive features (T, P)."""
        frames = self.frames_tensor(rgb, pixels)
        emb = self.embed(
            frames[None],
            self.pixel_features(pixels)[None],
            torch.as_tensor(np.asarray(proprio), dtype=torch.float32)[None],
        )
        actions = self.head.predict(emb, generator=generator)[0]
        return (actions * self.action_std + self.action_mean).numpy()
