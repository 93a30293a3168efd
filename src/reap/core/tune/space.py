"""Search spaces declared in config, and how a trial's parameters reach a training spec.

A space maps a dotted key of the variant's spec (``train.lr``, ``head.n_bins``) to a
distribution:

    train.lr:         {type: float, low: 1.0e-4, high: 3.0e-3, log: true}
    train.latent_dim: {type: int, low: 16, high: 64, step: 16}
    train.hidden:     {type: categorical, choices: [[128, 128], [256, 256]]}

Keys without a dot are read as ``train.<key>``.
"""

from __future__ import annotations

import copy
import json


def _full_key(key: str) -> str:
    return key if "." in key else f"train.{key}"


def model_or_train_key(key: str) -> str:
    """A search-space key of a spec {"model": ..., "train": ...} spelled out: ``lr`` is
    ``train.lr``, ``head.n_bins`` is ``model.head.n_bins``, ``train.``/``model.`` keys stay."""
    if "." not in key:
        return f"train.{key}"
    return key if key.split(".", 1)[0] in ("train", "model") else f"model.{key}"


def spell_out(space: dict, full_key=_full_key) -> dict:
    """The space with every key as ``full_key`` spells it (the study's parameter names);
    two keys that name the same spec entry are an error."""
    out = {}
    for key, dist in space.items():
        full = full_key(key)
        if full in out:
            raise ValueError(f"search space names {full} twice")
        out[full] = dist
    return out


def suggest(trial, space: dict) -> dict:
    """Ask the trial for one value per entry of `space`; return {dotted key: value}."""
    params = {}
    for key, dist in sorted(space.items()):
        name = _full_key(key)
        kind = dist["type"]
        if kind == "float":
            params[name] = trial.suggest_float(
                name, float(dist["low"]), float(dist["high"]), log=bool(dist.get("log", False)), step=dist.get("step")
            )
        elif kind == "int":
            params[name] = trial.suggest_int(
                name,
                int(dist["low"]),
                int(dist["high"]),
                step=int(dist.get("step", 1)),
                log=bool(dist.get("log", False)),
            )
        elif kind == "categorical":
            # Optuna stores categorical choices as JSON-able scalars; lists travel as JSON text.
            choices = [json.dumps(c) if isinstance(c, (list, dict)) else c for c in dist["choices"]]
            picked = trial.suggest_categorical(name, choices)
            params[name] = json.loads(picked) if isinstance(picked, str) and picked[:1] in "[{" else picked
        else:
            raise ValueError(f"search space {key}: unknown type {kind!r} (float, int or categorical)")
    return params


def decode_params(params: dict) -> dict:
    """Undo the JSON encoding of list-valued categorical choices in stored trial params."""
    return {k: json.loads(v) if isinstance(v, str) and v[:1] in "[{" else v for k, v in params.items()}


def apply_params(spec: dict, params: dict) -> dict:
    """A copy of `spec` with each dotted key set to its value (nested dicts created)."""
    out = copy.deepcopy(spec)
    for dotted, value in params.items():
        node = out
        *parents, leaf = _full_key(dotted).split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return out
