"""Chapter-5 training: one end-to-end schedule for all eight architectures of Table 5.1.

The thesis trains every model end to end on the same demonstrations (§5.1, §5.4): the
BC loss (or BeT's bin and offset losses, or DP's denoising loss) reaches the encoder
through the straight-through VQ, beside the bottleneck's own commitment or KL term.
What differs between variants is only which windows the head reads
(reap.ch5.dataset), whether BeT's k-means bins are fitted first, and, for the frozen
ResNet18 of VanillaBeT, that its features are computed once rather than every epoch.

Outputs in ``out_dir``: ``model.pt`` (reap.ch5.models checkpoint: architecture, weights,
action statistics, bins, codebook) and ``train_metrics.json`` (per-epoch training and
held-out losses, the split, parameter counts, throughput).  Everything except the
``timing`` block is a deterministic function of (data, spec, seed) on the CPU.  The run
is one MLflow run (job "train") tagged with the policy's own tags, among them
``encoder_pretrained``.
"""

from __future__ import annotations

import functools
import math
import sys
from typing import Unpack

import numpy as np
import torch
from tqdm import tqdm

from reap.ch5.dataset import (
    action_stats,
    first_demonstrations,
    load_ch5_frames,
    make_windows,
    split_by_demonstration,
    spread_subset,
    window_shape,
)
from reap.ch5.loops import WindowBatches, augment_images, validation_action_mse, validation_loss
from reap.ch5.models import build_policy, count_parameters, save_checkpoint
from reap.ch5.spec import resolve_train_spec
from reap.core.seeding import derived_seed, make_generator
from reap.core.train import Fit, JobOptions, Recipe, TrainingJob, shuffled, with_total

_SPLIT_TAG, _ORDER_TAG = 0x5915, 0x0D5E


def _features(policy, frames: np.ndarray, device: torch.device, chunk: int = 512) -> torch.Tensor:
    """Frozen-encoder features of every frame, computed once, in chunks (kept on the CPU)."""
    out = []
    with tqdm(
        total=len(frames), desc="resnet18 features", file=sys.stderr, mininterval=1.0, leave=False, unit="frame"
    ) as bar:
        for i in range(0, len(frames), chunk):
            x = torch.from_numpy(frames[i : i + chunk]).to(device).float().div_(255.0)
            out.append(policy.precompute_features(x, batch_size=chunk).cpu())
            bar.update(len(x))
    return torch.cat(out)


def _mockup_counts(data, mask) -> dict:
    ids, counts = np.unique(data.mockup[np.isin(data.traj, np.flatnonzero(mask))], return_counts=True)
    return {str(int(i)): int(c) for i, c in zip(ids, counts)}


def train_ch5_variant(variant: str, spec: dict, shard_paths, seed: int, out_dir, **options: Unpack[JobOptions]) -> dict:
    """Train one chapter-5 variant; write ``model.pt`` and ``train_metrics.json`` in ``out_dir``.

    ``spec`` = {"model": architecture overrides, "train": settings} (reap.ch5.spec).
    ``options`` (reap.core.train.JobOptions): ``callback(epoch, row)`` runs after every epoch
    (epochs count from 1) with that epoch's metrics (``val_loss``, ``val_action_mse``, ...),
    raising from it stops training and marks the tracked run KILLED (Optuna pruning);
    ``job``/``run_name`` label the MLflow run; ``track=False`` records nothing.  Returns the
    metrics written plus ``model_path``, ``metrics_path`` and ``run_id``.
    """
    seed = int(seed)
    resolved = resolve_train_spec(variant, spec, seed)
    t = resolved["train"]
    shard_paths = [str(p) for p in shard_paths]
    job = TrainingJob("ch5", variant, seed, out_dir, threads=t["threads"], **options)

    data = first_demonstrations(load_ch5_frames(shard_paths), t["demonstrations"])
    train_traj, val_traj = split_by_demonstration(
        data, float(t["val_fraction"]), np.random.default_rng(derived_seed(seed, _SPLIT_TAG))
    )
    train_steps = np.isin(data.traj, np.flatnonzero(train_traj))
    mean, std = action_stats(data.actions[train_steps])
    norm_actions = torch.from_numpy((data.actions - mean) / std)

    policy = build_policy(resolved["model"])
    policy.set_action_stats(mean, std)
    proprio = data.proprio(policy.proprio_keys)
    policy.set_proprio_stats(*action_stats(proprio[train_steps]))
    proprio = torch.from_numpy(proprio)
    policy.fit_head_to_actions(norm_actions[torch.from_numpy(train_steps)].numpy())
    policy.to(job.device)
    shape = window_shape(policy)
    tr_obs, tr_act = make_windows(data, train_traj, shape)
    va_obs, va_act = make_windows(data, val_traj, shape)
    if len(tr_obs) == 0 or len(va_obs) == 0:
        raise ValueError(
            f"{variant}: no {'training' if len(tr_obs) == 0 else 'validation'} windows of "
            f"{max(shape.obs_horizon, shape.action_horizon)} steps in {shard_paths}"
        )
    frozen = bool(getattr(policy.encoder, "frozen", False))
    source = _features(policy, data.frames, job.device) if frozen else torch.from_numpy(data.frames)
    train_b = WindowBatches(source, norm_actions, tr_obs, tr_act, job.device, features=frozen, proprio=proprio)
    val_b = WindowBatches(source, norm_actions, va_obs, va_act, job.device, features=frozen, proprio=proprio)
    val_rows = spread_subset(len(val_b), int(t["val_action_windows"]))
    tags = policy.tags()
    metrics = {
        "chapter": "ch5",
        "variant": variant,
        "seed": seed,
        "spec": resolved,
        "tags": tags,
        "data": {
            "shard_paths": shard_paths,
            "n_steps": len(data),
            "n_trajectories": data.n_trajectories,
            "n_demonstrations": len(data.groups),
            "n_train_trajectories": int(train_traj.sum()),
            "n_val_trajectories": int(val_traj.sum()),
            "n_train_windows": len(train_b),
            "n_val_windows": len(val_b),
            "n_val_action_windows": int(len(val_rows)),
            "train_steps_per_mockup": _mockup_counts(data, train_traj),
            "val_steps_per_mockup": _mockup_counts(data, val_traj),
            "val_demonstrations": [list(data.groups[g]) for g in np.unique(data.group[val_traj])],
            "window": {
                "obs_horizon": shape.obs_horizon,
                "action_horizon": shape.action_horizon,
                "pad_before": shape.pad_before,
                "pad_after": shape.pad_after,
            },
            "features_cached": frozen,
        },
        "action_mean": mean.tolist(),
        "action_std": std.tolist(),
        "parameters": count_parameters(policy),
        "epochs": [],
        "timing": {},
    }
    del data  # the frames live on in `source` (or are no longer needed at all)
    logged = {
        "data": {
            k: metrics["data"][k]
            for k in ("n_steps", "n_train_windows", "n_val_windows", "n_demonstrations", "n_val_trajectories")
        },
        "parameters": metrics["parameters"],
    }
    with job.tracked(metrics, params=resolved, inputs={"train": shard_paths}, tags=tags, logged=logged):
        augment = {} if frozen else dict(t["augment"])  # cached ResNet18 features cannot be augmented
        metrics["augment_applied"] = augment
        validate = functools.partial(_validate, policy, val_b, val_rows, seed)
        fit = _fit(job, policy, train_b, validate, t, seed, {k: v for k, v in augment.items() if v})
        metrics["epochs"] = fit.epochs
        last = fit.last(validate)  # epochs: 0 -- an untrained policy, still scored
        metrics["val_loss"], metrics["val_action_mse"] = last["val_loss"], last["val_action_mse"]
        metrics["best_val_loss"] = fit.lowest("val_loss", last)
        metrics["best_val_action_mse"] = fit.lowest("val_action_mse", last)
        metrics["timing"] = {**fit.timing(), "total_seconds": job.seconds(), "device": job.device_name}
        kept = fit.best_state is not None
        metrics["checkpoint"] = {
            "kind": t["checkpoint"],
            "epoch": fit.best_epoch if kept else len(fit.epochs),
            "val_action_mse": fit.best_score if kept else metrics["val_action_mse"],
        }
        meta = {
            "chapter": "ch5",
            "variant": variant,
            "seed": seed,
            "spec": resolved,
            "n_demonstrations": metrics["data"]["n_demonstrations"],
            # what the training was given, so Table 5.1 can say it per row
            "epochs": int(t["epochs"]),
            "optimiser_steps": fit.steps,
            "provenance": job.run.provenance,
        }
        summary = {k: metrics[k] for k in ("val_loss", "val_action_mse", "best_val_loss", "best_val_action_mse")}
        return job.save(
            policy,
            metrics,
            lambda path: save_checkpoint(path, policy, meta=meta),
            best=fit,
            summary=summary,
            spec=resolved,
        )


def _validate(policy, val_b: WindowBatches, val_rows: np.ndarray, seed: int) -> dict:
    """The held-out loss parts (``val_<part>``, ``val_loss`` their total) and ``val_action_mse``."""
    val = validation_loss(policy, val_b, seed)
    return {
        **{f"val_{k}": v for k, v in val.items()},
        "val_loss": val["total"],
        "val_action_mse": validation_action_mse(policy, val_b, val_rows, seed),
    }


def _fit(job: TrainingJob, policy, train_b: WindowBatches, validate, t: dict, seed: int, augment: dict) -> Fit:
    """The epochs: Adam on the trainable parameters, ``lr_schedule`` per optimiser step, the
    batch order and the augmentation drawn from one generator, ``checkpoint: best`` kept by
    ``val_action_mse`` (the figure that means the same for every head)."""
    order = make_generator(seed, _ORDER_TAG)
    bs = int(t["batch_size"])

    def epoch():
        for rows in shuffled(len(train_b), bs, order):
            yield len(rows), train_b.batch(rows)

    def step(batch: dict):
        if augment and "obs" in batch:  # cached features are never augmented
            batch["obs"] = augment_images(batch["obs"], order, **augment)
        return with_total(*policy.loss(batch))

    return job.fit(
        policy,
        Recipe.from_settings(t, optimiser="adam", lr_schedule=t["lr_schedule"]),
        epoch,
        step,
        steps_per_epoch=math.ceil(len(train_b) / bs),
        params=policy.trainable_parameters(),
        validate=validate,
        best="val_action_mse" if t["checkpoint"] == "best" else None,
        desc=f"{job.variant} s{seed}",
        show=("train_loss", "val_loss", "val_action_mse"),
    )
