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

from pathlib import Path
from typing import Unpack

from reap.ch7a.dataset import WindowBatches, load_demonstrations
from reap.ch7a.models.policy import Ch7aPolicy
from reap.ch7a.source import data_source
from reap.core.hdf5 import DatasetError
from reap.core.nn.fit import load_trained, train_and_save
from reap.core.train import JobOptions, TrainingJob

# 2: Diffusion Policy's prediction_type and clip range buffer
CHECKPOINT_FORMAT, CHECKPOINT_VERSION = "reap.ch7a_policy", 2
_ORDER_TAG, _MESH_TAG, _VAL_ACT_TAG = 0x7A0D, 0x7A3E, 0x7AAC


def load_policy(path: str | Path) -> tuple[Ch7aPolicy, dict]:
    """A trained pipeline in eval mode, and its checkpoint's meta."""
    return load_trained(
        path,
        CHECKPOINT_FORMAT,
        CHECKPOINT_VERSION,
        lambda ckpt: Ch7aPolicy(ckpt["spec"], ckpt["image_size"], seed=ckpt["meta"]["seed"]),
    )


def train_ch7a_pipeline(
    task: str,
    pipeline: str,
    spec: dict,
    obs_path: str | Path,
    seed: int,
    out_dir: str | Path,
    **options: Unpack[JobOptions],
) -> dict:
    """``spec`` = {"model": {encoder, head}, "train": {epochs, batch_size, lr, weight_decay, grad_clip,
    val_action_windows}}.

    ``options`` (reap.core.train.JobOptions): ``callback(epoch, row)`` runs after every epoch
    with its metrics, raising from it stops the training (Optuna pruning); ``job`` and
    ``run_name`` label the MLflow run (tuning trials); ``track=False`` records nothing.
    """
    t = spec["train"]
    job = TrainingJob("ch7a", f"{task}-{pipeline}", seed, out_dir, threads=int(t.get("threads", 1)), **options)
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
    with job.tracked(metrics, params=params, inputs={"train": [obs_path]}, tags={"data_source": source["kind"]}):
        return train_and_save(
            job, policy, train_b, valid_b, t, seed, metrics=metrics,
            checkpoint={
                "format": CHECKPOINT_FORMAT,
                "format_version": CHECKPOINT_VERSION,
                "spec": spec["model"],
                "image_size": image_size,
                "meta": {"chapter": "ch7a", "task": task, "pipeline": pipeline, "seed": seed},
            },
            order_tag=_ORDER_TAG, val_action_tag=_VAL_ACT_TAG, desc=f"{task} {pipeline} s{seed}",
        )  # fmt: skip
