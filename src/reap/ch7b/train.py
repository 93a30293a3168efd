"""Training one chapter-7b pipeline on the goal-conditioned demonstrations.

Behavioural cloning with the Diffusion Policy head's denoising loss (its prediction_type), by the same
epochs as chapter 7a (``reap.core.nn.fit`` on ``reap.core.train``'s loop: AdamW, cosine
schedule, validation loss and executed-action error after every epoch).  A seed reaches torch, the validation split,
the batch order and MESH's tie-breaking noise, so it gives the same weights on the CPU.
Writes ``model.pt`` and ``train_metrics.json``, and logs one MLflow run.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Unpack

import numpy as np

from reap.ch7b.dataset import GoalWindowBatches, load_goal_demonstrations, split_by_demonstration
from reap.ch7b.models import Ch7bPolicy
from reap.core.nn.fit import load_trained, train_and_save
from reap.core.seeding import derived_seed
from reap.core.train import JobOptions, TrainingJob

# 2: Diffusion Policy's prediction_type and clip range buffer
CHECKPOINT_FORMAT, CHECKPOINT_VERSION = "reap.ch7b_policy", 2
_SPLIT_TAG, _ORDER_TAG, _VAL_ACT_TAG = 0x7B01, 0x7B02, 0x7B03


def load_policy(path: str | Path) -> tuple[Ch7bPolicy, dict]:
    """A trained pipeline in eval mode, and its checkpoint's meta."""
    return load_trained(
        path,
        CHECKPOINT_FORMAT,
        CHECKPOINT_VERSION,
        lambda ckpt: Ch7bPolicy(ckpt["spec"], tuple(ckpt["image_shape"]), seed=ckpt["meta"]["seed"]),
    )


def seeded_split(demos, valid_fraction: float, seed: int):
    """(train, valid) demonstrations as a run of ``seed`` splits them (whole demonstrations held out)."""
    return split_by_demonstration(demos, float(valid_fraction), np.random.default_rng(derived_seed(seed, _SPLIT_TAG)))


def train_ch7b_pipeline(
    pipeline: str,
    spec: dict,
    shards: Sequence[str | Path],
    seed: int,
    out_dir: str | Path,
    **options: Unpack[JobOptions],
) -> dict:
    """``spec`` = {"model": {encoder, goal, head, proprio}, "train": {epochs, batch_size, lr,
    weight_decay, grad_clip, threads, valid_fraction, val_action_windows}}; ``options`` as for
    every chapter's training (reap.core.train.JobOptions: callback, track, job, run_name)."""
    t = spec["train"]
    job = TrainingJob("ch7b", pipeline, seed, out_dir, threads=int(t.get("threads", 1)), **options)
    demos = load_goal_demonstrations(shards)
    train, valid = seeded_split(demos, t["valid_fraction"], seed)
    image_shape = tuple(int(v) for v in demos.rgb.shape[1:3])
    policy = Ch7bPolicy(spec["model"], image_shape, seed=seed)
    policy.seed_mesh(seed)
    policy.fit_statistics(train.actions, train.proprio(policy.proprio_keys))
    train_b, valid_b = GoalWindowBatches(train, policy), GoalWindowBatches(valid, policy)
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
    with job.tracked(metrics, params={"pipeline": pipeline, **spec}, inputs={"train": [str(s) for s in shards]}):
        return train_and_save(
            job, policy, train_b, valid_b, t, seed, metrics=metrics,
            checkpoint={
                "format": CHECKPOINT_FORMAT,
                "format_version": CHECKPOINT_VERSION,
                "spec": spec["model"],
                "image_shape": list(image_shape),
                "meta": {"chapter": "ch7b", "pipeline": pipeline, "seed": seed},
            },
            order_tag=_ORDER_TAG, val_action_tag=_VAL_ACT_TAG, desc=f"ch7b {pipeline} s{seed}",
        )  # fmt: skip
