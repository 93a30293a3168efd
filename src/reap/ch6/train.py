"""Chapter-6 training: one target-position model (vq-rec, vq-norec, cnn-c2f) and seed, on spiral shards.

All modules train jointly on L = L_TP + beta L_VQ + lambda L_IR (Eq. 6.3; reap.ch6.models.servo)
with Adam, images augmented by brightness, contrast and Gaussian noise (§6.3).  The
held-out figure is `val_tp_error_mm`, the mean Euclidean error of the predicted grasp
point in mm on the held-out spirals (both window directions, no augmentation, eval mode
so the codebook stays put); it is what tuning minimises, because it means the same for
every variant whatever the loss weights.

Outputs in ``out_dir``: ``model.pt`` (reap.ch6.models checkpoint) and
``train_metrics.json`` (per-epoch train/val figures, split, parameter counts, timing).
Everything except the ``timing`` block is a deterministic function of (data, spec, seed)
on the CPU.  One MLflow run (job "train").
"""

from __future__ import annotations

import math
from typing import Unpack

import numpy as np
import torch

from reap.ch6.dataset import PairBatches, load_pairs, split_segments
from reap.ch6.models import build_model, count_parameters, save_checkpoint
from reap.ch6.spec import resolve_train_spec
from reap.core.device import to_device
from reap.core.seeding import derived_seed, make_generator
from reap.core.train import Fit, JobOptions, Recipe, TrainingJob, shuffled, with_total

_SPLIT_TAG, _ORDER_TAG, _AUG_TAG = 0x6501, 0x6502, 0x6503


def _accumulate(totals: dict, parts: dict, weight: int) -> None:
    for k, v in parts.items():
        totals[k] = totals.get(k, 0.0) + weight * float(v)


def _device_of(model) -> torch.device:
    return next(model.parameters()).device


@torch.no_grad()
def validate(model, batches: PairBatches, batch_size: int = 128) -> dict:
    """Mean loss parts over held-out windows, both directions, eval mode, no augmentation."""
    was = model.training
    model.eval()
    totals, n = {}, 0
    try:
        for reverse in (False, True):
            for i in range(0, len(batches), batch_size):
                rows = np.arange(i, min(i + batch_size, len(batches)))
                _, parts = model.loss(to_device(batches.batch(rows, np.full(len(rows), reverse)), _device_of(model)))
                _accumulate(totals, parts, len(rows))
                n += len(rows)
    finally:
        model.train(was)
    return {k: v / max(n, 1) for k, v in totals.items()}


def held_out(data: dict, val_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(segment id per sample, is-validation per sample): the split a run of `seed` trains on."""
    segment, val_segments = split_segments(
        data, float(val_fraction), np.random.default_rng(derived_seed(int(seed), _SPLIT_TAG))
    )
    return segment, val_segments[segment]


def train_ch6_variant(variant: str, spec: dict, shard_paths, seed: int, out_dir, **options: Unpack[JobOptions]) -> dict:
    """Train one variant and seed; write model.pt and train_metrics.json; return the metrics.

    ``options`` (reap.core.train.JobOptions): ``callback(epoch, row)`` runs after every
    epoch, raising from it (optuna.TrialPruned) stops training and marks the run KILLED;
    ``job``/``run_name`` label the MLflow run; ``track=False`` records nothing.
    """
    seed = int(seed)
    resolved = resolve_train_spec(variant, spec, seed)
    t, augment = resolved["train"], resolved["augment"]
    shard_paths = [str(p) for p in shard_paths]
    job = TrainingJob("ch6", variant, seed, out_dir, threads=t["threads"], **options)
    data = load_pairs(shard_paths)
    segment, is_val = held_out(data, t["val_fraction"], seed)
    model = build_model(resolved["model"]).to(job.device)
    train_b = PairBatches(data, np.flatnonzero(~is_val), segment, model.history)
    val_b = PairBatches(data, np.flatnonzero(is_val), segment, model.history)
    metrics = {
        "chapter": "ch6",
        "variant": variant,
        "seed": seed,
        "spec": resolved,
        "data": {
            "shard_paths": shard_paths,
            "n_pairs": int(len(segment)),
            "n_spirals": int(data["spiral"].max()) + 1,
            "n_train_windows": len(train_b),
            "n_val_windows": len(val_b),
            "val_spirals": sorted({int(s) for s in data["spiral"][is_val]}),
            "split": "by spiral" if data["spiral"].max() >= 1 else "top of the single spiral",
        },
        "parameters": count_parameters(model),
        "epochs": [],
        "timing": {},
    }
    tags = {
        "ch6_kind": resolved["model"]["kind"],
        "ch6_reconstruction": str(bool(resolved["model"].get("reconstruction", False))).lower(),
        "ch6_vq": str(resolved["model"]["kind"] == "vq").lower(),
    }
    logged = {
        "data": {k: metrics["data"][k] for k in ("n_pairs", "n_spirals", "n_train_windows", "n_val_windows")},
        "parameters": metrics["parameters"],
    }
    with job.tracked(metrics, params=resolved, inputs={"train": shard_paths}, tags=tags, logged=logged):
        fit = _fit(job, model, train_b, val_b, t, augment, seed)
        metrics["epochs"] = fit.epochs
        last = fit.last(lambda: _validate(model, val_b))  # epochs: 0 -- the untrained model, still scored
        metrics["val_loss"] = last["val_loss"]
        metrics["val_tp_error_mm"] = last["val_tp_error_mm"]
        metrics["best_val_tp_error_mm"] = fit.lowest("val_tp_error_mm", last)
        metrics["timing"] = {**fit.timing(), "total_seconds": job.seconds()}
        metrics["device"] = job.device_name
        meta = {"chapter": "ch6", "variant": variant, "seed": seed, "spec": resolved, "provenance": job.run.provenance}
        summary = {k: metrics[k] for k in ("val_loss", "val_tp_error_mm", "best_val_tp_error_mm")}
        return job.save(
            model, metrics, lambda path: save_checkpoint(path, model, meta=meta), summary=summary, spec=resolved
        )


def _validate(model, val_b: PairBatches) -> dict:
    """The held-out loss parts as ``val_<part>``, ``val_loss`` their total."""
    val = {f"val_{k}": v for k, v in validate(model, val_b).items()}
    return {**val, "val_loss": val["val_total"]}


def _fit(job: TrainingJob, model, train_b: PairBatches, val_b: PairBatches, t: dict, augment: dict, seed: int) -> Fit:
    """The epochs: Adam at a constant rate; each a shuffled pass (or a random
    ``max_train_windows`` of it), every window shown reversed with ``reverse_prob`` and
    augmented, both drawn from the chapter's own generator."""
    order = make_generator(seed, _ORDER_TAG)
    rng = np.random.default_rng(derived_seed(seed, _AUG_TAG))
    bs = int(t["batch_size"])
    limit = int(t["max_train_windows"]) if t["max_train_windows"] else None

    def epoch():
        for rows in shuffled(len(train_b), bs, order, limit):
            rows = rows.numpy()
            reverse = rng.uniform(size=len(rows)) < float(augment["reverse_prob"])
            yield len(rows), to_device(train_b.batch(rows, reverse, augment, rng), job.device)

    return job.fit(
        model,
        Recipe.from_settings(t, optimiser="adam", lr_schedule="constant"),
        epoch,
        lambda batch: with_total(*model.loss(batch)),
        steps_per_epoch=math.ceil(min(len(train_b), limit or len(train_b)) / bs),
        validate=lambda: _validate(model, val_b),
        desc=f"{job.variant} s{seed}",
        show=("train_loss", "val_loss", "val_tp_error_mm"),
    )
