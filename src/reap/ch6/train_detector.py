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

import math

import numpy as np
import torch

from reap.ch6.data import augment_images, read_detection_dataset
from reap.ch6.models import average_precision, build_model, count_parameters, save_checkpoint
from reap.ch6.spec import resolve_detector_spec
from reap.core.seeding import derived_seed, make_generator
from reap.core.train import Recipe, TrainingJob, shuffled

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
    seed = int(seed)
    resolved = resolve_detector_spec(spec, seed)
    t, augment = resolved["train"], resolved["augment"]
    # On the CPU whatever the config's device: its batches (images and lists of boxes) and
    # its AP scoring stay there, and the detector is small.
    job = TrainingJob("ch6", "yolo-vs", seed, out_dir, threads=t["threads"], track=track, device="cpu")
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
    with job.tracked(metrics, params=resolved, inputs={"train": [data_path]}, tags={"ch6_kind": "detector"}):
        order = make_generator(seed, _ORDER_TAG)
        rng = np.random.default_rng(derived_seed(seed, _AUG_TAG))
        bs = int(t["batch_size"])

        def epoch():
            for rows in shuffled(len(train_idx), bs, order):
                sel = train_idx[rows.numpy()]
                yield len(sel), _batch(images[sel], [boxes[j] for j in sel], augment, rng)

        @torch.no_grad()
        def validate() -> dict:
            model.eval()
            _, parts = model.loss(*_batch(images[val_idx], [boxes[j] for j in val_idx], None, None))
            return {f"val_{k}": v for k, v in parts.items()}

        recipe = Recipe.from_settings(t, optimiser="adamw", lr_schedule="cosine", schedule_every="epoch")
        fit = job.fit(
            model,
            recipe,
            epoch,
            lambda batch: model.loss(*batch),
            steps_per_epoch=math.ceil(len(train_idx) / bs),
            validate=validate,
            desc=f"yolo-vs s{seed}",
        )
        metrics["epochs"] = fit.epochs
        metrics["val"] = evaluate_detector(model, images[val_idx], [boxes[j] for j in val_idx])
        metrics["train_fit"] = evaluate_detector(model, images[train_idx], [boxes[j] for j in train_idx])
        timing = fit.timing()
        metrics["timing"] = {k: timing[k] for k in ("train_seconds", "seconds_per_epoch")}
        metrics["timing"]["total_seconds"] = job.seconds()
        meta = {
            "chapter": "ch6",
            "variant": "yolo-vs",
            "seed": seed,
            "spec": resolved,
            "provenance": job.run.provenance,
        }
        summary = {
            f"val_{k}": float(v)
            for k, v in metrics["val"].items()
            if isinstance(v, (int, float)) and not (isinstance(v, float) and math.isnan(v))
        }
        return job.save(model, metrics, lambda path: save_checkpoint(path, model, meta=meta), summary=summary)
