"""The chapter-5 training spec: model overrides plus training settings, resolved and checked.

    model:  overrides of the variant's architecture (reap.ch5.architecture.variant_spec), e.g.
            {head: {n_bins: 24}, bottleneck: {beta: 0.5}, resnet18_weights: path}
    train:  batch_size, lr, weight_decay, epochs, threads, val_fraction,
            val_action_windows, grad_clip, lr_schedule, checkpoint, augment, demonstrations

The resolved spec (every default filled in, the model's full architecture included) is
what MLflow records and the config hash covers, so two runs with one hash trained the
same network the same way.  Unknown ``train`` keys are errors rather than silently
ignored typos.  The model's ``seed`` is always the run's seed: initialisation, k-means
bins and the VQ's data initialisation then change with the seed like everything else.
"""

from __future__ import annotations

import copy

from reap.ch5.architecture import variant_spec

DEFAULT_TRAIN = {
    "batch_size": 64,
    "lr": 1e-3,
    "weight_decay": 0.0,
    "epochs": 10,
    "threads": 1,
    "val_fraction": 0.1,
    # Validation windows whose predicted action is scored (val_action_mse); a fixed,
    # evenly spread subset, because Diffusion Policy must run its whole reverse process.
    "val_action_windows": 256,
    "grad_clip": None,
    # Learning rate per optimiser step: "cosine" (from lr down to 0 over the run) or "constant".
    "lr_schedule": "cosine",
    # "best": model.pt holds the weights of the epoch with the lowest val_action_mse
    # (the number that means the same for every head); "last": those of the final epoch.
    "checkpoint": "best",
    # Training-image augmentation (reap.ch5.loops.augment_images): shift in pixels,
    # brightness and contrast as relative ranges.  The thesis names none for chapter 5
    # (it names brightness and contrast for chapter 6); with tens rather than hundreds of
    # demonstrations, a small shift is what keeps the encoder from memorising scenes.
    "augment": {"shift": 4, "brightness": 0.2, "contrast": 0.2},
    # Train (and validate) on the first N recorded demonstrations only; null: all of them.
    # The data-scaling study sets it; Table 5.1 uses every demonstration.
    "demonstrations": None,
}
AUGMENT_KEYS = ("shift", "brightness", "contrast")
CHECKPOINTS = ("best", "last")
# Where a model trains is no part of what it computes, so no spec names it (a spec's
# settings make its config hash and its jobs' params: changing one retrains).
NOT_A_TRAINING_SETTING = "not a training setting: the config's top-level `device` (REAP_DEVICE) says where models run"


def resolve_train_spec(variant: str, spec: dict, seed: int) -> dict:
    """{"model": resolved architecture, "train": resolved settings}; raise on bad values."""
    spec = dict(spec or {})
    unknown = set(spec) - {"model", "train"}
    if unknown:
        raise ValueError(f"unknown top-level keys in the chapter-5 spec: {sorted(unknown)} (model, train)")
    model = copy.deepcopy(dict(spec.get("model") or {}))
    model["seed"] = int(seed)
    train = dict(spec.get("train") or {})
    if "device" in train:
        raise ValueError(f"spec.train.device: {NOT_A_TRAINING_SETTING}")
    bad = set(train) - set(DEFAULT_TRAIN)
    if bad:
        raise ValueError(f"unknown keys in spec.train: {sorted(bad)}")
    resolved = copy.deepcopy(DEFAULT_TRAIN)
    augment = train.pop("augment", None) or {}
    resolved.update(copy.deepcopy(train))
    bad = set(augment) - set(AUGMENT_KEYS)
    if bad:
        raise ValueError(f"unknown keys in spec.train.augment: {sorted(bad)} ({', '.join(AUGMENT_KEYS)})")
    resolved["augment"].update(augment)
    _check(resolved)
    return {"model": variant_spec(variant, model), "train": resolved}


def _positive_int(t: dict, key: str, minimum: int = 1) -> None:
    v = t[key]
    if not isinstance(v, int) or isinstance(v, bool) or v < minimum:
        raise ValueError(f"spec.train.{key} must be an integer >= {minimum}, got {v!r}")


def _check(t: dict) -> None:
    for key in ("batch_size", "threads"):
        _positive_int(t, key)
    _positive_int(t, "epochs", 0)
    _positive_int(t, "val_action_windows", 0)
    if not float(t["lr"]) > 0:
        raise ValueError("spec.train.lr must be positive")
    if float(t["weight_decay"]) < 0:
        raise ValueError("spec.train.weight_decay must be non-negative")
    if not 0.0 < float(t["val_fraction"]) < 1.0:
        raise ValueError("spec.train.val_fraction must lie strictly between 0 and 1")
    if t["grad_clip"] is not None and not float(t["grad_clip"]) > 0:
        raise ValueError("spec.train.grad_clip must be null or positive")
    if t["demonstrations"] is not None:
        _positive_int(t, "demonstrations", 2)
    if t["lr_schedule"] not in ("cosine", "constant"):
        raise ValueError(f"spec.train.lr_schedule must be cosine or constant, got {t['lr_schedule']!r}")
    if t["checkpoint"] not in CHECKPOINTS:
        raise ValueError(f"spec.train.checkpoint must be one of {CHECKPOINTS}, got {t['checkpoint']!r}")
    aug = t["augment"]
    if not isinstance(aug["shift"], int) or isinstance(aug["shift"], bool) or aug["shift"] < 0:
        raise ValueError(f"spec.train.augment.shift must be an integer >= 0, got {aug['shift']!r}")
    for key in ("brightness", "contrast"):
        if not 0.0 <= float(aug[key]) <= 1.0:
            raise ValueError(f"spec.train.augment.{key} must lie in [0, 1], got {aug[key]!r}")
