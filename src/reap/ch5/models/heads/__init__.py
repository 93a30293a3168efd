"""Action decoders of chapter 5: Dense (FC), BeT (bins + offsets + small GPT), Diffusion (1-D U-Net)."""

from reap.ch5.models.heads.base import ActionHead
from reap.ch5.models.heads.bet import BeTHead
from reap.ch5.models.heads.dense import DenseHead
from reap.ch5.models.heads.diffusion import DiffusionHead

__all__ = ["ActionHead", "BeTHead", "DenseHead", "DiffusionHead", "build_head"]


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
