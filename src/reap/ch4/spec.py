"""The chapter-4 training spec: defaults, validation and the resolved form that is logged.

The resolved spec (every default filled in) is what goes to MLflow as parameters and into
the config hash, so two runs with the same hash trained with exactly the same settings.
Unknown keys under ``train`` are errors: a typo there would otherwise silently fall back to
a default and change the experiment without anyone noticing.
"""

from __future__ import annotations

import copy

DEFAULT_TRAIN = {
    "batch_size": 64,
    "lr": 1e-3,
    "latent_dim": 32,
    "kl_weight": 1.0,
    "hidden": [256, 256],
    "channels": [16, 32, 64, 64],
    "epochs": {"random_vae": 10, "expert_vae": 10, "joint": 20},
    "threads": 1,
    "val_fraction": 0.1,
}
OBSERVATIONS = ("gray", "depth")


def resolve_spec(spec: dict) -> dict:
    """Return a deep copy of ``spec`` with training defaults filled in; raise on bad values."""
    out = copy.deepcopy(dict(spec))
    if out.get("observation") not in OBSERVATIONS:
        raise ValueError(f"spec.observation must be one of {OBSERVATIONS}, got {out.get('observation')!r}")
    if not isinstance(out.get("pretrain_random"), bool):
        raise ValueError("spec.pretrain_random must be true or false")
    train = dict(out.get("train") or {})
    unknown = set(train) - set(DEFAULT_TRAIN)
    if unknown:
        raise ValueError(f"unknown keys in spec.train: {sorted(unknown)}")
    epochs = dict(train.get("epochs") or {})
    unknown = set(epochs) - set(DEFAULT_TRAIN["epochs"])
    if unknown:
        raise ValueError(f"unknown keys in spec.train.epochs: {sorted(unknown)}")
    resolved = copy.deepcopy(DEFAULT_TRAIN)
    resolved.update({k: v for k, v in train.items() if k != "epochs"})
    resolved["epochs"].update(epochs)
    for key in ("hidden", "channels"):
        if isinstance(resolved[key], tuple):
            resolved[key] = list(resolved[key])
    _check(resolved)
    out["train"] = resolved
    return out


def _check(t: dict) -> None:
    for key in ("batch_size", "latent_dim", "threads"):
        if not isinstance(t[key], int) or isinstance(t[key], bool) or t[key] < 1:
            raise ValueError(f"spec.train.{key} must be a positive integer, got {t[key]!r}")
    for key, n in t["epochs"].items():
        if not isinstance(n, int) or isinstance(n, bool) or n < 0:
            raise ValueError(f"spec.train.epochs.{key} must be a non-negative integer, got {n!r}")
    if not float(t["lr"]) > 0:
        raise ValueError("spec.train.lr must be positive")
    if float(t["kl_weight"]) < 0:
        raise ValueError("spec.train.kl_weight must be non-negative")
    if not 0.0 < float(t["val_fraction"]) < 1.0:
        raise ValueError("spec.train.val_fraction must lie strictly between 0 and 1")
    for key in ("hidden", "channels"):
        widths = t[key]
        if not isinstance(widths, list) or not all(isinstance(w, int) and w > 0 for w in widths):
            raise ValueError(f"spec.train.{key} must be a list of positive integers")
    if not t["channels"]:
        raise ValueError("spec.train.channels must not be empty")
