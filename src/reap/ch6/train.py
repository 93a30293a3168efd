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

import json
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from reap.ch6.dataset import PairBatches, load_pairs, split_segments
from reap.ch6.models import build_model, count_parameters, save_checkpoint
from reap.ch6.spec import resolve_train_spec
from reap.core.device import describe, resolve_device, to_device
from reap.core.io import atomic_write_text
from reap.core.seeding import derived_seed, make_generator, seed_everything
from reap.core.tracking import maybe_tracked_run

_SPLIT_TAG, _ORDER_TAG, _AUG_TAG = 0x6501, 0x6502, 0x6503


def _accumulate(totals: dict, parts: dict, weight: int) -> None:
    for k, v in parts.items():
        totals[k] = totals.get(k, 0.0) + weight * float(v)


def _device_of(model) -> torch.device:
    return next(model.parameters()).device


def train_epoch(
    model,
    batches: PairBatches,
    t: dict,
    augment: dict,
    optimizer,
    order: torch.Generator,
    rng: np.random.Generator,
    progress=None,
) -> dict:
    """One shuffled pass (or a random `max_train_windows` of it); sample-weighted mean loss parts."""
    model.train()
    perm = torch.randperm(len(batches), generator=order).numpy()
    if t["max_train_windows"]:
        perm = perm[: int(t["max_train_windows"])]
    totals, n, bs = {}, 0, int(t["batch_size"])
    for i in range(0, len(perm), bs):
        rows = perm[i : i + bs]
        reverse = rng.uniform(size=len(rows)) < float(augment["reverse_prob"])
        loss, parts = model.loss(to_device(batches.batch(rows, reverse, augment, rng), _device_of(model)))
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if t["grad_clip"]:
            torch.nn.utils.clip_grad_norm_(model.parameters(), float(t["grad_clip"]))
        optimizer.step()
        _accumulate(totals, parts, len(rows))
        n += len(rows)
        if progress is not None:
            progress.update(1)
            progress.set_postfix(loss=f"{parts['total']:.4g}", err_mm=f"{parts['tp_error_mm']:.1f}", refresh=False)
    return {**{k: v / max(n, 1) for k, v in totals.items()}, "samples": n}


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


def train_ch6_variant(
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
    """Train one variant and seed; write model.pt and train_metrics.json; return the metrics.

    ``callback(epoch, row)`` runs after every epoch; raising from it (optuna.TrialPruned)
    stops training and marks the run KILLED.
    """
    wall0 = time.perf_counter()
    seed = int(seed)
    resolved = resolve_train_spec(variant, spec, seed)
    t, augment = resolved["train"], resolved["augment"]
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    shard_paths = [str(p) for p in shard_paths]
    seed_everything(seed, torch_threads=t["threads"])
    data = load_pairs(shard_paths)
    segment, val_segments = split_segments(
        data, float(t["val_fraction"]), np.random.default_rng(derived_seed(seed, _SPLIT_TAG))
    )
    is_val = val_segments[segment]
    model = build_model(resolved["model"]).to(resolve_device())  # REAP_DEVICE (config `device`)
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
    with maybe_tracked_run(
        track,
        chapter="ch6",
        variant=variant,
        seed=seed,
        job=job,
        params=resolved,
        run_name=run_name,
        inputs={"train": [str(p) for p in shard_paths]},
    ) as run:
        metrics["provenance"] = run.provenance
        run.set_tags(tags)
        run.log_params(
            {
                "data": {k: metrics["data"][k] for k in ("n_pairs", "n_spirals", "n_train_windows", "n_val_windows")},
                "parameters": metrics["parameters"],
            }
        )
        optimizer = torch.optim.Adam(model.parameters(), lr=float(t["lr"]), weight_decay=float(t["weight_decay"]))
        order = make_generator(seed, _ORDER_TAG)
        rng = np.random.default_rng(derived_seed(seed, _AUG_TAG))
        epochs, bs = int(t["epochs"]), int(t["batch_size"])
        per_epoch = min(len(train_b), int(t["max_train_windows"] or len(train_b)))
        seconds, samples = 0.0, 0
        with tqdm(
            total=epochs * math.ceil(per_epoch / bs),
            desc=f"{variant} s{seed}",
            file=sys.stderr,
            mininterval=1.0,
            dynamic_ncols=True,
            leave=False,
        ) as bar:
            for epoch in range(1, epochs + 1):
                t0 = time.perf_counter()
                tr = train_epoch(model, train_b, t, augment, optimizer, order, rng, bar)
                seconds += time.perf_counter() - t0
                samples += tr.pop("samples")
                val = validate(model, val_b)
                row = {
                    "epoch": epoch,
                    **{f"train_{k}": v for k, v in tr.items()},
                    **{f"val_{k}": v for k, v in val.items()},
                }
                row["train_loss"], row["val_loss"] = row["train_total"], row["val_total"]
                metrics["epochs"].append(row)
                run.log_metrics({k: v for k, v in row.items() if k != "epoch"}, step=epoch)
                bar.write(
                    f"[{variant} s{seed}] epoch {epoch}/{epochs} loss {row['train_loss']:.4g} "
                    f"val {row['val_loss']:.4g} val error {row['val_tp_error_mm']:.2f} mm",
                    file=sys.stderr,
                )
                if callback is not None:
                    callback(epoch, row)
        last = (
            metrics["epochs"][-1] if metrics["epochs"] else {f"val_{k}": v for k, v in validate(model, val_b).items()}
        )
        metrics["val_loss"] = last.get("val_loss", last.get("val_total"))
        metrics["val_tp_error_mm"] = last["val_tp_error_mm"]
        metrics["best_val_tp_error_mm"] = min(
            [r["val_tp_error_mm"] for r in metrics["epochs"]] or [metrics["val_tp_error_mm"]]
        )
        metrics["timing"] = {
            "train_seconds": seconds,
            "train_samples": samples,
            "samples_per_s": samples / seconds if seconds > 0 else None,
            "seconds_per_epoch": seconds / epochs if epochs else None,
            "total_seconds": time.perf_counter() - wall0,
        }
        metrics["device"] = describe(_device_of(model))
        model.to("cpu")  # checkpoints load anywhere, a robot's CPU included
        model_path, metrics_path = out_dir / "model.pt", out_dir / "train_metrics.json"
        save_checkpoint(
            model_path,
            model,
            meta={"chapter": "ch6", "variant": variant, "seed": seed, "spec": resolved, "provenance": run.provenance},
        )
        atomic_write_text(metrics_path, json.dumps(metrics, indent=2, sort_keys=True) + "\n")
        run.log_metrics({k: metrics[k] for k in ("val_loss", "val_tp_error_mm", "best_val_tp_error_mm")})
        run.log_checkpoint(model_path)
        run.log_artifact(metrics_path)
        run.log_dict(resolved, "spec.json")
    return {
        **metrics,
        "model_path": str(model_path),
        "metrics_path": str(metrics_path),
        "run_id": getattr(run, "run_id", None),
    }
