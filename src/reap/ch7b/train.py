"""Training one chapter-7b pipeline on the goal-conditioned demonstrations.

Behavioural cloning with the Diffusion Policy head's denoising loss (its prediction_type), by the same
epochs as chapter 7a (``reap.core.nn.fit``: AdamW, cosine schedule, validation loss and
executed-action error after every epoch).  A seed reaches torch, the validation split,
the batch order and MESH's tie-breaking noise, so it gives the same weights on the CPU.
Writes ``model.pt`` and ``train_metrics.json``, and logs one MLflow run.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from reap.ch7b.dataset import GoalWindowBatches, load_goal_demonstrations, split_by_demonstration
from reap.ch7b.models import Ch7bPolicy
from reap.core.checkpoint import load_checkpoint
from reap.core.nn.fit import train_and_save
from reap.core.seeding import derived_seed, seed_everything
from reap.core.tracking import maybe_tracked_run

# 2: Diffusion Policy's prediction_type and clip range buffer
CHECKPOINT_FORMAT, CHECKPOINT_VERSION = "reap.ch7b_policy", 2
_SPLIT_TAG, _ORDER_TAG, _VAL_ACT_TAG = 0x7B01, 0x7B02, 0x7B03


def load_policy(path: str | Path) -> tuple[Ch7bPolicy, dict]:
    """A trained pipeline in eval mode, and its checkpoint's meta."""
    ckpt = load_checkpoint(path, CHECKPOINT_FORMAT, CHECKPOINT_VERSION)
    policy = Ch7bPolicy(ckpt["spec"], tuple(ckpt["image_shape"]), seed=ckpt["meta"]["seed"])
    policy.load_state_dict(ckpt["state_dict"])
    policy.seed_mesh(ckpt["meta"]["seed"])
    return policy.eval(), ckpt["meta"]


def train_ch7b_pipeline(
    pipeline: str,
    spec: dict,
    shards: Sequence[str | Path],
    seed: int,
    out_dir: str | Path,
    *,
    track: bool = True,
    callback: Callable[[int, dict], None] | None = None,
    job: str = "train",
    run_name: str | None = None,
) -> dict:
    """``spec`` = {"model": {encoder, goal, head, proprio}, "train": {epochs, batch_size, lr,
    weight_decay, grad_clip, threads, valid_fraction, val_action_windows}}."""
    t, wall0 = spec["train"], time.perf_counter()
    seed_everything(seed, torch_threads=int(t.get("threads", 1)))
    demos = load_goal_demonstrations(shards)
    train, valid = split_by_demonstration(
        demos, float(t["valid_fraction"]), np.random.default_rng(derived_seed(seed, _SPLIT_TAG))
    )
    image_shape = tuple(int(v) for v in demos.rgb.shape[1:3])
    policy = Ch7bPolicy(spec["model"], image_shape, seed=seed)
    policy.seed_mesh(seed)
    policy.fit_statistics(train.actions, train.proprio(policy.proprio_keys))
    train_b, valid_b = GoalWindowBatches(train, policy), GoalWindowBatches(valid, policy)
    out_dir = Path(out_dir)
    metrics = {
        "chapter": "ch7b",
        "pipeline": pipeline,
        "seed": seed,
        "spec": spec,
        "data": {
            "train_demonstrations": int(len(np.unique(train.group))),
            "valid_demonstrations": int(len(np.unique(valid.group))),
            "train_windows": len(train_b),
            "image_shape": list(image_shape),
        },
        "parameters": int(sum(p.numel() for p in policy.parameters())),
    }
    with maybe_tracked_run(
        track, chapter="ch7b", variant=pipeline, seed=seed, job=job, params={"pipeline": pipeline, **spec},
        inputs={"train": [str(s) for s in shards]}, run_name=run_name,
    ) as run:  # fmt: skip
        model_path = train_and_save(
            policy, train_b, valid_b, t, seed, run=run, metrics=metrics, out_dir=out_dir, started=wall0,
            checkpoint={
                "format": CHECKPOINT_FORMAT,
                "format_version": CHECKPOINT_VERSION,
                "spec": spec["model"],
                "image_shape": list(image_shape),
                "meta": {"chapter": "ch7b", "pipeline": pipeline, "seed": seed},
            },
            order_tag=_ORDER_TAG, val_action_tag=_VAL_ACT_TAG, callback=callback, desc=f"ch7b {pipeline} s{seed}",
        )  # fmt: skip
    return {**metrics, "model_path": str(model_path)}
