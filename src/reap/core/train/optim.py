"""The optimiser and learning-rate schedule a training's settings name.

Chapters differ only in the names their settings give (chapter 4 and 6: Adam at a constant
rate; chapter 5: Adam with its own ``lr_schedule``; chapters 7a and 7b and chapter 6's
detector: AdamW and a cosine), so the construction lives here once and a recipe
(``reap.core.train.loop.Recipe``) says which.
"""

from __future__ import annotations

import torch

OPTIMISERS = {"adam": torch.optim.Adam, "adamw": torch.optim.AdamW}
SCHEDULES = ("cosine", "constant")


def make_optimiser(params, kind: str, lr: float, weight_decay: float = 0.0) -> torch.optim.Optimizer:
    """``kind`` (adam | adamw) over ``params`` in one group: no chapter groups its parameters."""
    if kind not in OPTIMISERS:
        raise ValueError(f"unknown optimiser {kind!r} ({', '.join(OPTIMISERS)})")
    return OPTIMISERS[kind](params, lr=float(lr), weight_decay=float(weight_decay))


def make_lr_schedule(optimizer, kind: str, total_steps: int):
    """Per-step learning-rate schedule: "cosine" decays from lr to 0 over ``total_steps``
    (as diffusion_policy and most BC recipes do; the last epochs then settle instead of
    jumping about the minimum), "constant" keeps lr.  None for constant, and for a run of
    no steps (nothing would ever step it)."""
    if kind not in SCHEDULES:
        raise ValueError(f"unknown learning-rate schedule {kind!r} ({', '.join(SCHEDULES)})")
    if kind == "constant" or total_steps <= 0:
        return None
    return torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, T_max=int(total_steps))
