"""Action decoders: Dense (FC), BeT (bins + offsets + small GPT), Diffusion Policy (1-D U-Net).

Chapter 5 puts them behind its lean conv encoders; chapter 7a behind ResNet18 or the RepL
module.  A head sees embeddings, never images (``base``).
"""

import contextlib

import torch

from reap.core.nn.heads.base import ActionHead
from reap.core.nn.heads.bet import BeTHead
from reap.core.nn.heads.dense import DenseHead
from reap.core.nn.heads.diffusion import DiffusionHead

__all__ = [
    "ActionHead",
    "BeTHead",
    "DenseHead",
    "DiffusionHead",
    "build_head",
    "executed_action_error",
    "most_likely_bins",
    "set_inference_steps",
]


def build_head(cfg: dict, in_dim: int, action_dim: int, seed: int = 0) -> ActionHead:
    """Head from a resolved head spec (see builder.resolve_spec)."""
    kw = {k: v for k, v in cfg.items() if k != "type"}
    kind = cfg["type"]
    if kind == "dense":
        return DenseHead(in_dim, action_dim, **kw)
    if kind == "bet":
        return BeTHead(in_dim, action_dim, seed=seed, **kw)
    if kind == "diffusion":
        return DiffusionHead(in_dim, action_dim, **kw)
    raise ValueError(f"unknown head type {kind!r}")


def set_inference_steps(head: ActionHead, steps: int | None) -> int | None:
    """Denoising steps a Diffusion Policy head runs per plan (None leaves the trained setting);
    None for a head that does not denoise."""
    if not hasattr(head, "num_inference_steps"):
        return None
    if steps is not None:
        if not 1 <= int(steps) <= head.num_train_timesteps:
            raise ValueError(f"num_inference_steps must be in 1..{head.num_train_timesteps}, got {steps}")
        head.num_inference_steps = int(steps)
    return int(head.num_inference_steps)


@contextlib.contextmanager
def most_likely_bins(head: ActionHead):
    """A BeT head that picks its most likely bin instead of drawing one, for the duration."""
    sample = getattr(head, "sample", None)
    if sample is not None:
        head.sample = False
    try:
        yield head
    finally:
        if sample is not None:
            head.sample = sample


def executed_action_error(head: ActionHead, emb: torch.Tensor, actions: torch.Tensor, generator) -> torch.Tensor:
    """Per-window mean squared error of the actions a head executes from each window's current
    frame against the recorded ones (both in the head's normalised units): comparable across
    heads and BeT bin counts, unlike their losses."""
    start, steps = head.obs_horizon - 1, head.exec_horizon
    pred = head.predict(emb, generator)
    return ((pred - actions[:, start : start + steps]) ** 2).mean(dim=(1, 2))
