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

import json
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path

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
from reap.ch5.loops import WindowBatches, make_lr_schedule, train_epoch, validation_action_mse, validation_loss
from reap.ch5.models import build_policy, count_parameters, save_checkpoint
from reap.ch5.spec import resolve_train_spec
from reap.core.device import describe, resolve_device
from reap.core.io import atomic_write_text
from reap.core.seeding import derived_seed, make_generator, seed_everything
from reap.core.tracking import maybe_tracked_run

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


def train_ch5_variant(
    variant: str,
    spec: dict,
    shard_paths,
    seed: int,
    out_dir,
    *,
    callback: Callable[[int, dict], None] | None = None,
    track: bool = True,
    run_name: str | None = None,
    job: str = "train",
) -> dict:
    """Train one chapter-5 variant; write ``model.pt`` and ``train_metrics.json`` in ``out_dir``.

    ``spec`` = {"model": architecture overrides, "train": settings} (reap.ch5.spec).
    ``callback(epoch, row)`` runs after every epoch (epochs count from 1) with that epoch's
    metrics (``val_loss``, ``val_action_mse``, ...); raising from it stops training and
    marks the tracked run KILLED (Optuna pruning).  ``job``/``run_name`` label the MLflow
    run; ``track=False`` records nothing.  Returns the metrics written plus
    ``model_path``, ``metrics_path`` and ``run_id``.
    """
    wall0 = time.perf_counter()
    seed = int(seed)
    resolved = resolve_train_spec(variant, spec, seed)
    t = resolved["train"]
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    shard_paths = [str(p) for p in shard_paths]
    device = resolve_device()  # REAP_DEVICE (config `device`)

    seed_everything(seed, torch_threads=t["threads"])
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
    policy.to(device)
    shape = window_shape(policy)
    tr_obs, tr_act = make_windows(data, train_traj, shape)
    va_obs, va_act = make_windows(data, val_traj, shape)
    if len(tr_obs) == 0 or len(va_obs) == 0:
        raise ValueError(
            f"{variant}: no {'training' if len(tr_obs) == 0 else 'validation'} windows of "
            f"{max(shape.obs_horizon, shape.action_horizon)} steps in {shard_paths}"
        )
    frozen = bool(getattr(policy.encoder, "frozen", False))
    source = _features(policy, data.frames, device) if frozen else torch.from_numpy(data.frames)
    train_b = WindowBatches(source, norm_actions, tr_obs, tr_act, device, features=frozen, proprio=proprio)
    val_b = WindowBatches(source, norm_actions, va_obs, va_act, device, features=frozen, proprio=proprio)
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

    with maybe_tracked_run(
        track,
        chapter="ch5",
        variant=variant,
        seed=seed,
        job=job,
        params=resolved,
        run_name=run_name,
        inputs={"train": shard_paths},
    ) as run:
        metrics["provenance"] = run.provenance
        run.set_tags(tags)
        run.log_params(
            {
                "data": {
                    k: metrics["data"][k]
                    for k in ("n_steps", "n_train_windows", "n_val_windows", "n_demonstrations", "n_val_trajectories")
                },
                "parameters": metrics["parameters"],
            }
        )
        optimizer = torch.optim.Adam(
            policy.trainable_parameters(), lr=float(t["lr"]), weight_decay=float(t["weight_decay"])
        )
        order = make_generator(seed, _ORDER_TAG)
        epochs, bs = int(t["epochs"]), int(t["batch_size"])
        total_steps = epochs * math.ceil(len(train_b) / bs)  # optimiser steps of the whole run
        scheduler = make_lr_schedule(optimizer, t["lr_schedule"], total_steps)
        augment = {} if frozen else dict(t["augment"])  # cached ResNet18 features cannot be augmented
        metrics["augment_applied"] = augment
        seconds, samples = 0.0, 0
        best_state, best_epoch, best_score = None, 0, math.inf
        with tqdm(
            total=total_steps,
            desc=f"{variant} s{seed}",
            file=sys.stderr,
            mininterval=1.0,
            dynamic_ncols=True,
            leave=False,
        ) as bar:
            for epoch in range(1, epochs + 1):
                t0 = time.perf_counter()
                tr = train_epoch(policy, train_b, bs, optimizer, order, t["grad_clip"], bar, augment, scheduler)
                seconds += time.perf_counter() - t0
                samples += tr.pop("samples")
                val = validation_loss(policy, val_b, seed)
                row = {
                    "epoch": epoch,
                    **{f"train_{k}": v for k, v in tr.items()},
                    **{f"val_{k}": v for k, v in val.items()},
                    "val_loss": val["total"],
                    "val_action_mse": validation_action_mse(policy, val_b, val_rows, seed),
                }
                row["train_loss"] = row["train_total"]
                metrics["epochs"].append(row)
                if t["checkpoint"] == "best" and row["val_action_mse"] < best_score:
                    best_score, best_epoch = row["val_action_mse"], epoch
                    best_state = {k: v.detach().cpu().clone() for k, v in policy.state_dict().items()}
                run.log_metrics({k: v for k, v in row.items() if k != "epoch"}, step=epoch)
                bar.write(
                    f"[{variant} s{seed}] epoch {epoch}/{epochs} loss {row['train_loss']:.5g} "
                    f"val {row['val_loss']:.5g} val_action_mse {row['val_action_mse']:.5g}",
                    file=sys.stderr,
                )
                if callback is not None:
                    callback(epoch, row)  # may raise (optuna.TrialPruned) to stop early

        if metrics["epochs"]:
            last = metrics["epochs"][-1]
            metrics["val_loss"], metrics["val_action_mse"] = last["val_loss"], last["val_action_mse"]
        else:  # epochs: 0 -- an untrained policy, still scored
            metrics["val_loss"] = validation_loss(policy, val_b, seed)["total"]
            metrics["val_action_mse"] = validation_action_mse(policy, val_b, val_rows, seed)
        metrics["best_val_loss"] = min([r["val_loss"] for r in metrics["epochs"]] or [metrics["val_loss"]])
        metrics["best_val_action_mse"] = min(
            [r["val_action_mse"] for r in metrics["epochs"]] or [metrics["val_action_mse"]]
        )
        metrics["timing"] = {
            "train_seconds": seconds,
            "train_samples": samples,
            "samples_per_s": samples / seconds if seconds > 0 else None,
            "seconds_per_epoch": seconds / epochs if epochs else None,
            "total_seconds": time.perf_counter() - wall0,
            "device": describe(device),
        }

        model_path, metrics_path = out_dir / "model.pt", out_dir / "train_metrics.json"
        policy.cpu()
        if best_state is not None:
            policy.load_state_dict(best_state)
        metrics["checkpoint"] = {
            "kind": t["checkpoint"],
            "epoch": best_epoch if best_state is not None else len(metrics["epochs"]),
            "val_action_mse": best_score if best_state is not None else metrics["val_action_mse"],
        }
        save_checkpoint(
            model_path,
            policy,
            meta={
                "chapter": "ch5",
                "variant": variant,
                "seed": seed,
                "spec": resolved,
                "n_demonstrations": metrics["data"]["n_demonstrations"],
                # what the training was given, so Table 5.1 can say it per row
                "epochs": epochs,
                "optimiser_steps": total_steps,
                "provenance": run.provenance,
            },
        )
        atomic_write_text(metrics_path, json.dumps(metrics, indent=2, sort_keys=True) + "\n")
        run.log_metrics({k: metrics[k] for k in ("val_loss", "val_action_mse", "best_val_loss", "best_val_action_mse")})
        run.log_checkpoint(model_path)
        run.log_artifact(metrics_path)
        run.log_dict(resolved, "spec.json")

    return {
        **metrics,
        "model_path": str(model_path),
        "metrics_path": str(metrics_path),
        "run_id": getattr(run, "run_id", None),
    }
