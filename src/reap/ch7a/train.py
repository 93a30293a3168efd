"""Training one chapter-7a pipeline (BeT, DP, ModifiedBeT or ModifiedDP) on one task's observations.

Behavioural cloning on robomimic's ``mask/train`` demonstrations with the head's own loss
(BeT: focal loss on k-means bins plus offsets; DP: the denoising MSE on its prediction_type's
target), AdamW with a cosine schedule, after every epoch the validation loss on ``mask/valid`` and the executed
actions' error there (``val_action_mse``, comparable across heads and BeT bin counts: the
tuning objective).  Seeds reach
torch, the batch order and MESH's tie-breaking noise, so a seed gives the same weights on
the CPU.  Writes ``model.pt`` (weights, spec, statistics; ``weights_only`` loadable) and
``train_metrics.json``, and logs one MLflow run; both records carry the observation file's
``data_source`` (``reap.ch7a.source``: robomimic's download or scripted demonstrations).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from reap.ch7a.dataset import WindowBatches, load_demonstrations
from reap.ch7a.models.policy import Ch7aPolicy
from reap.ch7a.source import data_source
from reap.core.checkpoint import load_checkpoint
from reap.core.hdf5 import DatasetError
from reap.core.nn.fit import train_and_save
from reap.core.seeding import seed_everything
from reap.core.tracking import maybe_tracked_run

# 2: Diffusion Policy's prediction_type and clip range buffer
CHECKPOINT_FORMAT, CHECKPOINT_VERSION = "reap.ch7a_policy", 2
_ORDER_TAG, _MESH_TAG, _VAL_ACT_TAG = 0x7A0D, 0x7A3E, 0x7AAC


def load_policy(path: str | Path) -> tuple[Ch7aPolicy, dict]:
    """A trained pipeline in eval mode, and its checkpoint's meta."""
    ckpt = load_checkpoint(path, CHECKPOINT_FORMAT, CHECKPOINT_VERSION)
    policy = Ch7aPolicy(ckpt["spec"], ckpt["image_size"], seed=ckpt["meta"]["seed"])
    policy.load_state_dict(ckpt["state_dict"])
    policy.seed_mesh(ckpt["meta"]["seed"])
    return policy.eval(), ckpt["meta"]


def train_ch7a_pipeline(
    task: str,
    pipeline: str,
    spec: dict,
    obs_path: str | Path,
    seed: int,
    out_dir: str | Path,
    *,
    track: bool = True,
    callback: Callable[[int, dict], None] | None = None,
    job: str = "train",
    run_name: str | None = None,
) -> dict:
    """``spec`` = {"model": {encoder, head}, "train": {epochs, batch_size, lr, weight_decay, grad_clip,
    val_action_windows}}.

    ``callback(epoch, row)`` runs after every epoch with its metrics; raising from it stops the
    training (Optuna pruning).  ``job`` and ``run_name`` label the MLflow run (tuning trials).
    """
    t, wall0 = spec["train"], time.perf_counter()
    seed_everything(seed, torch_threads=int(t.get("threads", 1)))
    source = data_source(obs_path)
    train = load_demonstrations(obs_path, "train")
    try:
        valid = load_demonstrations(obs_path, "valid")
    except DatasetError:
        valid = None  # a dataset too small to hold any out
    image_size = int(train.images["agentview_image"].shape[1])
    policy = Ch7aPolicy(spec["model"], image_size, seed=seed)
    policy.seed_mesh(seed)
    policy.fit_statistics(train.actions, train.proprio)
    train_b = WindowBatches(train, policy.obs_horizon, policy.action_horizon)
    valid_b = WindowBatches(valid, policy.obs_horizon, policy.action_horizon) if valid else None
    out_dir = Path(out_dir)
    metrics = {
        "chapter": "ch7a",
        "task": task,
        "pipeline": pipeline,
        "seed": seed,
        "spec": spec,
        "data_source": source,
        "data": {
            "train_demonstrations": len(train.names),
            "valid_demonstrations": len(valid.names) if valid else 0,
            "train_windows": len(train_b),
            "image_size": image_size,
        },
        "parameters": int(sum(p.numel() for p in policy.parameters())),
        "epochs": [],
    }
    params = {"task": task, "pipeline": pipeline, "data_source": source, **spec}
    with maybe_tracked_run(
        track, chapter="ch7a", variant=f"{task}-{pipeline}", seed=seed, job=job, params=params,
        inputs={"train": [obs_path]}, run_name=run_name,
    ) as run:  # fmt: skip
        run.set_tags({"data_source": source["kind"]})
        model_path = train_and_save(
            policy, train_b, valid_b, t, seed, run=run, metrics=metrics, out_dir=out_dir, started=wall0,
            checkpoint={
                "format": CHECKPOINT_FORMAT,
                "format_version": CHECKPOINT_VERSION,
                "spec": spec["model"],
                "image_size": image_size,
                "meta": {"chapter": "ch7a", "task": task, "pipeline": pipeline, "seed": seed},
            },
            order_tag=_ORDER_TAG, val_action_tag=_VAL_ACT_TAG, callback=callback, desc=f"{task} {pipeline} s{seed}",
        )  # fmt: skip
    return {**metrics, "model_path": str(model_path)}
