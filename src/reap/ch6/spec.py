"""The chapter-6 training spec: model overrides, loss weights, training and augmentation settings.

    model:    overrides of the variant's architecture (reap.ch6.models.variant_spec), e.g.
              {decoder: {hidden: [256]}, vq: {codebook_size: 512}, cnn: {hidden: [128]}}
    loss:     beta (commitment weight, VQ variants), lambda_rec (reconstruction weight;
              vq-rec only, null = the variant's default, 1.0)
    train:    batch_size, lr, weight_decay, epochs, threads, val_fraction, grad_clip,
              max_train_windows (null = all; a spread subset per epoch otherwise)
    augment:  enabled, brightness, contrast, noise_std (reap.ch6.data.augment_images, §6.3),
              reverse_prob (a window is shown in reverse time order with this probability,
              so the LSTM also sees the gripper descend, as it does when servoing)

Detector spec (yolo-vs): model (detector overrides), train (as above, own defaults),
augment (enabled, brightness, contrast, noise_std, hflip).

Unknown keys are errors; the resolved spec is what MLflow records and the checkpoint
stores.  The model's seed is always the run's seed.
"""

from __future__ import annotations

import copy

from reap.ch6.architecture import LEARNED_VARIANTS, variant_spec

DEFAULT_TRAIN = {
    "batch_size": 64,
    "lr": 1e-3,
    "weight_decay": 0.0,
    "epochs": 10,
    "threads": 1,
    "val_fraction": 0.15,
    "grad_clip": None,
    "max_train_windows": None,
}
DEFAULT_AUGMENT = {"enabled": True, "brightness": 0.15, "contrast": 0.25, "noise_std": 0.03, "reverse_prob": 0.5}
DEFAULT_LOSS = {"beta": 0.25, "lambda_rec": None}
DETECTOR_TRAIN = {
    "batch_size": 16,
    "lr": 2e-3,
    "weight_decay": 5e-4,
    "epochs": 60,
    "threads": 1,
    "val_fraction": 0.2,
    "grad_clip": 10.0,
}
DETECTOR_AUGMENT = {"enabled": True, "brightness": 0.15, "contrast": 0.25, "noise_std": 0.03, "hflip": True}


def _block(spec: dict, key: str, defaults: dict) -> dict:
    given = dict(spec.get(key) or {})
    bad = set(given) - set(defaults)
    if bad:
        raise ValueError(f"unknown keys in spec.{key}: {sorted(bad)}")
    return {**copy.deepcopy(defaults), **copy.deepcopy(given)}


def _top(spec: dict, allowed: set) -> dict:
    spec = dict(spec or {})
    unknown = set(spec) - allowed
    if unknown:
        raise ValueError(f"unknown top-level keys in the chapter-6 spec: {sorted(unknown)} ({sorted(allowed)})")
    return spec


def _check_train(t: dict) -> None:
    for key in ("batch_size", "threads"):
        if not isinstance(t[key], int) or isinstance(t[key], bool) or t[key] < 1:
            raise ValueError(f"spec.train.{key} must be an integer >= 1, got {t[key]!r}")
    if not isinstance(t["epochs"], int) or t["epochs"] < 0:
        raise ValueError(f"spec.train.epochs must be an integer >= 0, got {t['epochs']!r}")
    if not float(t["lr"]) > 0:
        raise ValueError("spec.train.lr must be positive")
    if not 0.0 < float(t["val_fraction"]) < 1.0:
        raise ValueError("spec.train.val_fraction must lie strictly between 0 and 1")


def resolve_train_spec(variant: str, spec: dict, seed: int) -> dict:
    """{"model", "loss", "train", "augment"}, resolved; the loss weights written into the model spec."""
    if variant not in LEARNED_VARIANTS:
        raise ValueError(f"{variant!r} is not trained on the spirals (one of {LEARNED_VARIANTS})")
    spec = _top(spec, {"model", "loss", "train", "augment"})
    loss = _block(spec, "loss", DEFAULT_LOSS)
    model = copy.deepcopy(dict(spec.get("model") or {}))
    model["seed"] = int(seed)
    if variant.startswith("vq-"):
        model.setdefault("vq", {})["beta"] = float(loss["beta"])
        if loss["lambda_rec"] is not None:
            if variant != "vq-rec" and float(loss["lambda_rec"]) != 0.0:
                raise ValueError(f"loss.lambda_rec applies to vq-rec only ({variant} has no image decoder)")
            if variant == "vq-rec":
                model["lambda_rec"] = float(loss["lambda_rec"])
    resolved_model = variant_spec(variant, model)
    loss["lambda_rec"] = float(resolved_model.get("lambda_rec", 0.0)) if resolved_model.get("reconstruction") else 0.0
    if not variant.startswith("vq-"):
        loss["beta"] = 0.0
    train = _block(spec, "train", DEFAULT_TRAIN)
    _check_train(train)
    return {"model": resolved_model, "loss": loss, "train": train, "augment": _block(spec, "augment", DEFAULT_AUGMENT)}


def resolve_detector_spec(spec: dict, seed: int) -> dict:
    spec = _top(spec, {"model", "train", "augment"})
    model = {**copy.deepcopy(dict(spec.get("model") or {})), "seed": int(seed)}
    train = _block(spec, "train", DETECTOR_TRAIN)
    _check_train(train)
    return {
        "model": variant_spec("yolo-vs", model),
        "train": train,
        "augment": _block(spec, "augment", DETECTOR_AUGMENT),
    }
