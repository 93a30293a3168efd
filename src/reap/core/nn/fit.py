"""Behavioural cloning of a windowed policy: the epochs of chapters 7a and 7b.

A policy here has ``loss(batch)``, ``embed_batch(batch)``, ``normalise_actions`` and a
``head`` (``reap.core.nn.heads``); ``batches`` has ``len`` and ``batch(rows)``.  Training:
AdamW with a cosine schedule over every optimiser step, gradient clipping, the batch
order from its own seeded generator; after every epoch the validation loss (the noise
and timesteps a Diffusion Policy draws are the same every epoch) and the executed
actions' error (``executed_action_error``, comparable across heads and BeT bin counts).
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

from reap.core.checkpoint import atomic_torch_save
from reap.core.device import OnDevice, describe, resolve_device
from reap.core.io import atomic_write_text
from reap.core.nn.heads import executed_action_error, most_likely_bins
from reap.core.seeding import forked_rng, make_generator


def mean_loss(policy, batches, batch_size: int, seed: int) -> float:
    policy.eval()
    total, n = 0.0, 0
    # DP draws noise and timesteps: the same ones every epoch, and the training's own
    # generators (CPU and CUDA) carry on afterwards as if validation had not run
    with torch.no_grad(), forked_rng(seed):
        for i in range(0, len(batches), batch_size):
            rows = np.arange(i, min(i + batch_size, len(batches)))
            loss, _ = policy.loss(batches.batch(rows))
            total, n = total + float(loss.detach()) * len(rows), n + len(rows)
    policy.train()
    return total / max(n, 1)


def val_action_mse(policy, batches, windows: int, batch_size: int, generator: torch.Generator) -> float:
    """Executed-action error on ``windows`` evenly spaced validation windows (normalised units)."""
    rows = np.unique(np.linspace(0, len(batches) - 1, num=min(int(windows), len(batches))).round().astype(int))
    total = 0.0
    policy.eval()
    with torch.no_grad(), most_likely_bins(policy.head) as head:
        for i in range(0, len(rows), batch_size):
            batch = batches.batch(rows[i : i + batch_size])
            emb = policy.embed_batch(batch)
            total += float(
                executed_action_error(head, emb, policy.normalise_actions(batch["actions"]), generator).sum()
            )
    policy.train()
    return total / max(len(rows), 1)


def fit_epochs(
    policy,
    train_batches,
    valid_batches,
    settings: dict,
    seed: int,
    *,
    order_tag: int,
    val_action_tag: int,
    log_metrics: Callable[[dict, int], None],
    callback: Callable[[int, dict], None] | None = None,
    desc: str = "train",
) -> list[dict]:
    """Train ``policy`` in place for ``settings["epochs"]``; one metrics row per epoch.

    ``settings``: epochs, batch_size, lr, weight_decay, grad_clip, val_action_windows.
    ``callback(epoch, row)`` may raise to stop early (Optuna pruning).
    """
    optimizer = torch.optim.AdamW(
        policy.parameters(), lr=float(settings["lr"]), weight_decay=float(settings["weight_decay"])
    )
    epochs, bs = int(settings["epochs"]), int(settings["batch_size"])
    steps = epochs * math.ceil(len(train_batches) / bs)
    scheduler = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, T_max=max(steps, 1))
    order = make_generator(seed, order_tag)
    rows_out = []
    policy.train()
    with tqdm(total=steps, desc=desc, file=sys.stderr, mininterval=1.0, leave=False) as bar:
        for epoch in range(1, epochs + 1):
            total, n = 0.0, 0
            for rows in torch.randperm(len(train_batches), generator=order).split(bs):
                loss, _ = policy.loss(train_batches.batch(rows.numpy()))
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                torch.nn.utils.clip_grad_norm_(policy.parameters(), float(settings["grad_clip"]))
                optimizer.step()
                scheduler.step()
                total, n = total + float(loss.detach()) * len(rows), n + len(rows)
                bar.update(1)
            row = {"epoch": epoch, "train_loss": total / max(n, 1)}
            if valid_batches is not None:
                row["val_loss"] = mean_loss(policy, valid_batches, bs, seed)
                row["val_action_mse"] = val_action_mse(
                    policy,
                    valid_batches,
                    int(settings["val_action_windows"]),
                    bs,
                    make_generator(seed, val_action_tag),
                )
            rows_out.append(row)
            log_metrics({k: v for k, v in row.items() if k != "epoch"}, epoch)
            if callback is not None:
                callback(epoch, row)
    return rows_out


def train_and_save(
    policy,
    train_batches,
    valid_batches,
    settings: dict,
    seed: int,
    *,
    run,
    metrics: dict,
    checkpoint: dict,
    out_dir: str | Path,
    started: float,
    order_tag: int,
    val_action_tag: int,
    callback: Callable[[int, dict], None] | None = None,
    desc: str = "train",
) -> Path:
    """``fit_epochs`` inside the MLflow ``run``, then ``model.pt`` (``checkpoint`` with the
    weights and the run's provenance) and ``train_metrics.json`` (``metrics`` with the epochs,
    the last validation figures and the seconds since ``started``), both atomic and logged."""
    device = resolve_device()
    metrics["provenance"] = run.provenance
    metrics["device"] = describe(device)
    policy.to(device)
    metrics["epochs"] = fit_epochs(
        policy,
        OnDevice(train_batches, device),
        None if valid_batches is None else OnDevice(valid_batches, device),
        settings,
        seed,
        order_tag=order_tag,
        val_action_tag=val_action_tag,
        log_metrics=lambda row, step: run.log_metrics(row, step=step),
        callback=callback,
        desc=desc,
    )
    last = metrics["epochs"][-1] if metrics["epochs"] else {}
    metrics.update({k: last[k] for k in ("val_loss", "val_action_mse") if k in last})
    metrics["seconds"] = time.perf_counter() - started
    policy.to("cpu")  # checkpoints load anywhere, a robot's CPU included
    model_path, metrics_path = Path(out_dir) / "model.pt", Path(out_dir) / "train_metrics.json"
    meta = {**checkpoint["meta"], "provenance": run.provenance}
    atomic_torch_save({**checkpoint, "state_dict": policy.state_dict(), "meta": meta}, model_path)
    atomic_write_text(metrics_path, json.dumps(metrics, indent=2, sort_keys=True) + "\n")
    run.log_checkpoint(model_path)
    run.log_artifact(metrics_path)
    return model_path
