"""Training yolo-vs's detector on the rendered, automatically labelled detection set.

The thesis annotated 200 images of mushroom clusters by hand; here the boxes come from
the renderer's segmentation mask (reap.ch6.data.write_detection_dataset).  A random
`val_fraction` of the images is held out; after training the detector is scored on them
with AP@0.5 (single class) and the precision / recall of its detections at the
confidence threshold the controller uses.  Augmentation: brightness, contrast, Gaussian
noise (as for the servo models) and a horizontal flip (boxes mirrored).

Outputs in ``out_dir``: model.pt (reap.ch6.models checkpoint, variant yolo-vs) and
train_metrics.json.  Deterministic on the CPU for a given (data, spec, seed).  One MLflow
run (chapter ch6, variant yolo-vs, job "train").
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from reap.ch6.data import augment_images, read_detection_dataset
from reap.ch6.models import average_precision, build_model, count_parameters, save_checkpoint
from reap.ch6.spec import resolve_detector_spec
from reap.core.io import atomic_write_text
from reap.core.seeding import derived_seed, make_generator, seed_everything
from reap.core.tracking import maybe_tracked_run

_SPLIT_TAG, _ORDER_TAG, _AUG_TAG = 0x6D01, 0x6D02, 0x6D03


def _batch(images: np.ndarray, boxes: list, augment: dict | None, rng: np.random.Generator | None):
    if augment is not None and augment["enabled"]:
        x = augment_images(images, rng, augment["brightness"], augment["contrast"], augment["noise_std"])
        if augment["hflip"]:
            width = images.shape[2]
            flip = rng.uniform(size=len(images)) < 0.5
            x[flip] = x[flip][:, :, ::-1]
            boxes = [
                np.stack([width - b[:, 2], b[:, 1], width - b[:, 0], b[:, 3]], 1) if f and len(b) else b
                for b, f in zip(boxes, flip)
            ]
        x = torch.from_numpy(np.ascontiguousarray(x))
    else:
        x = torch.from_numpy(images).float().div_(255.0)
    return x.permute(0, 3, 1, 2).contiguous(), boxes


def evaluate_detector(model, images: np.ndarray, boxes: list) -> dict:
    """AP@0.5 over all scores (threshold 0.01) and precision / recall at the model's threshold."""
    ap = average_precision(model.detect(images, conf_threshold=0.01), boxes, 0.5)
    at = average_precision(model.detect(images), boxes, 0.5)
    return {
        "ap50": ap["ap"],
        "precision": at["precision"],
        "recall": at["recall"],
        "ground_truth": ap["ground_truth"],
        "conf_threshold": model.conf_threshold,
    }


def train_ch6_detector(spec: dict, data_path, seed: int, out_dir, *, track: bool = True) -> dict:
    wall0 = time.perf_counter()
    seed = int(seed)
    resolved = resolve_detector_spec(spec, seed)
    t, augment = resolved["train"], resolved["augment"]
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    seed_everything(seed, torch_threads=t["threads"])
    data = read_detection_dataset(data_path)
    images, boxes = data["images"], data["boxes_per_image"]
    n = len(images)
    n_val = max(1, int(round(float(t["val_fraction"]) * n)))
    if n - n_val < 1:
        raise ValueError(f"{data_path}: {n} images are too few to hold {n_val} out")
    perm = np.random.default_rng(derived_seed(seed, _SPLIT_TAG)).permutation(n)
    val_idx, train_idx = np.sort(perm[:n_val]), np.sort(perm[n_val:])
    model = build_model(resolved["model"])
    metrics = {
        "chapter": "ch6",
        "variant": "yolo-vs",
        "seed": seed,
        "spec": resolved,
        "data": {
            "path": str(data_path),
            "n_images": n,
            "n_boxes": int(len(data["boxes"])),
            "n_train_images": len(train_idx),
            "n_val_images": len(val_idx),
        },
        "parameters": count_parameters(model),
        "epochs": [],
    }
    with maybe_tracked_run(
        track, chapter="ch6", variant="yolo-vs", seed=seed, job="train", params=resolved, inputs={"train": [data_path]}
    ) as run:
        metrics["provenance"] = run.provenance
        run.set_tags({"ch6_kind": "detector"})
        optimizer = torch.optim.AdamW(model.parameters(), lr=float(t["lr"]), weight_decay=float(t["weight_decay"]))
        epochs, bs = int(t["epochs"]), int(t["batch_size"])
        sched = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, T_max=max(1, epochs))
        order = make_generator(seed, _ORDER_TAG)
        rng = np.random.default_rng(derived_seed(seed, _AUG_TAG))
        seconds = 0.0
        with tqdm(total=epochs, desc=f"yolo-vs s{seed}", file=sys.stderr, mininterval=1.0, leave=False) as bar:
            for epoch in range(1, epochs + 1):
                t0 = time.perf_counter()
                model.train()
                totals, count = {}, 0
                rows = train_idx[torch.randperm(len(train_idx), generator=order).numpy()]
                for i in range(0, len(rows), bs):
                    sel = rows[i : i + bs]
                    x, b = _batch(images[sel], [boxes[j] for j in sel], augment, rng)
                    loss, parts = model.loss(x, b)
                    optimizer.zero_grad(set_to_none=True)
                    loss.backward()
                    if t["grad_clip"]:
                        torch.nn.utils.clip_grad_norm_(model.parameters(), float(t["grad_clip"]))
                    optimizer.step()
                    for k, v in parts.items():
                        totals[k] = totals.get(k, 0.0) + v * len(sel)
                    count += len(sel)
                sched.step()
                seconds += time.perf_counter() - t0
                model.eval()
                with torch.no_grad():
                    xv, bv = _batch(images[val_idx], [boxes[j] for j in val_idx], None, None)
                    _, vparts = model.loss(xv, bv)
                row = {
                    "epoch": epoch,
                    **{f"train_{k}": v / max(count, 1) for k, v in totals.items()},
                    **{f"val_{k}": v for k, v in vparts.items()},
                }
                metrics["epochs"].append(row)
                run.log_metrics({k: v for k, v in row.items() if k != "epoch"}, step=epoch)
                bar.update(1)
                bar.set_postfix(loss=f"{row['train_total']:.4g}", val=f"{row['val_total']:.4g}", refresh=False)
        metrics["val"] = evaluate_detector(model, images[val_idx], [boxes[j] for j in val_idx])
        metrics["train_fit"] = evaluate_detector(model, images[train_idx], [boxes[j] for j in train_idx])
        metrics["timing"] = {
            "train_seconds": seconds,
            "seconds_per_epoch": seconds / epochs if epochs else None,
            "total_seconds": time.perf_counter() - wall0,
        }
        model_path, metrics_path = out_dir / "model.pt", out_dir / "train_metrics.json"
        save_checkpoint(
            model_path,
            model,
            meta={"chapter": "ch6", "variant": "yolo-vs", "seed": seed, "spec": resolved, "provenance": run.provenance},
        )
        atomic_write_text(metrics_path, json.dumps(metrics, indent=2, sort_keys=True) + "\n")
        run.log_metrics(
            {
                f"val_{k}": float(v)
                for k, v in metrics["val"].items()
                if isinstance(v, (int, float)) and not (isinstance(v, float) and math.isnan(v))
            }
        )
        run.log_checkpoint(model_path)
        run.log_artifact(metrics_path)
    return {
        **metrics,
        "model_path": str(model_path),
        "metrics_path": str(metrics_path),
        "run_id": getattr(run, "run_id", None),
    }
