"""Behavioural cloning of a windowed policy: what chapters 7a and 7b hand the core loop.

A policy here has ``loss(batch)``, ``embed_batch(batch)``, ``normalise_actions`` and a
``head`` (``reap.core.nn.heads``); ``batches`` has ``len`` and ``batch(rows)``.  The epochs
are ``reap.core.train``'s: AdamW with a cosine schedule over every optimiser step, gradient
clipping, the batch order from its own seeded generator.  What is this module's: after every
epoch the validation loss (the noise and timesteps a Diffusion Policy draws are the same
every epoch) and the executed actions' error (``executed_action_error``, comparable across
heads and BeT bin counts), and the checkpoint's layout.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from reap.core.checkpoint import atomic_torch_save, load_checkpoint
from reap.core.device import OnDevice
from reap.core.nn.heads import executed_action_error, most_likely_bins
from reap.core.nn.windows import evenly_spaced
from reap.core.seeding import forked_rng, make_generator
from reap.core.train import Recipe, TrainingJob, shuffled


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
    rows = evenly_spaced(len(batches), windows)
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


def train_and_save(
    job: TrainingJob,
    policy,
    train_batches,
    valid_batches,
    settings: dict,
    seed: int,
    *,
    metrics: dict,
    checkpoint: dict,
    order_tag: int,
    val_action_tag: int,
    desc: str = "train",
) -> dict:
    """Train ``policy`` inside ``job``'s open run; write ``model.pt`` (``checkpoint`` with the
    weights and the run's provenance) and ``train_metrics.json`` (``metrics`` with the epochs,
    the last validation figures and the job's seconds).  Returns what ``job.save`` returns."""
    bs = int(settings["batch_size"])
    train_b = OnDevice(train_batches, job.device)
    valid_b = None if valid_batches is None else OnDevice(valid_batches, job.device)
    order = make_generator(seed, order_tag)

    def epoch():
        for rows in shuffled(len(train_b), bs, order):
            yield len(rows), train_b.batch(rows.numpy())

    def step(batch):
        loss, _ = policy.loss(batch)
        return loss, {"loss": loss.detach()}

    def validate() -> dict:
        windows, generator = int(settings["val_action_windows"]), make_generator(seed, val_action_tag)
        return {
            "val_loss": mean_loss(policy, valid_b, bs, seed),
            "val_action_mse": val_action_mse(policy, valid_b, windows, bs, generator),
        }

    metrics["device"] = job.device_name
    fit = job.fit(
        policy,
        Recipe.from_settings(settings, optimiser="adamw", lr_schedule="cosine"),
        epoch,
        step,
        steps_per_epoch=math.ceil(len(train_b) / bs),
        validate=None if valid_b is None else validate,
        desc=desc,
    )
    metrics["epochs"] = fit.epochs
    last = fit.epochs[-1] if fit.epochs else {}
    metrics.update({k: last[k] for k in ("val_loss", "val_action_mse") if k in last})
    metrics["seconds"] = job.seconds()

    def write(path):
        meta = {**checkpoint["meta"], "provenance": job.run.provenance}
        atomic_torch_save({**checkpoint, "state_dict": policy.state_dict(), "meta": meta}, path)

    return job.save(policy, metrics, write)


def load_trained(path, checkpoint_format: str, version: int, build) -> tuple:
    """A policy ``train_and_save`` wrote, in eval mode, and its checkpoint's meta; ``build(ckpt)``
    makes the chapter's untrained network from the checkpoint's spec.  MESH's tie-breaking
    noise is reseeded with the training's seed, as it was when the policy trained."""
    ckpt = load_checkpoint(path, checkpoint_format, version)
    policy = build(ckpt)
    policy.load_state_dict(ckpt["state_dict"])
    policy.seed_mesh(ckpt["meta"]["seed"])
    return policy.eval(), ckpt["meta"]
