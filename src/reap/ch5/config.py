"""Chapter 5's configuration: the values the Snakemake rules derive from ``config["ch5"]``
(per-variant specs, tuning settings, shard seeds, the scaling study) and the cross-key checks."""

from __future__ import annotations

import copy
from collections.abc import Mapping

import numpy as np

from reap.core.mappings import deep_merge

RESERVED_CH5_NAMES = frozenset({"data", "expert_trace", "scaling"})
CH5_MODEL_PARTS = ("encoder", "bottleneck", "head")


def ch5_variant_spec(config: Mapping, variant: str) -> dict:
    """The JSON spec ``reap ch5-train --spec`` receives: this variant's architecture and
    training settings, and nothing of any other variant (so editing one reruns one)."""
    ch5 = config["ch5"]
    entry = ch5["variants"][variant]
    # Parts as {type: ..., ...}, never a bare type name, so tuned parameters such as
    # head.n_bins have a mapping to land in.
    model = {
        part: {"type": entry[part]} if isinstance(entry[part], str) else copy.deepcopy(entry[part])
        for part in CH5_MODEL_PARTS
    }
    if model["encoder"]["type"] == "resnet18_frozen" and ch5["resnet18_weights"]:
        model["resnet18_weights"] = ch5["resnet18_weights"]
    if "proprio" in entry:
        model["proprio"] = list(entry["proprio"])
    return {"model": model, "train": deep_merge(ch5["train"], entry.get("train", {}))}


def ch5_tune_spec(config: Mapping, variant: str) -> dict:
    spec = ch5_variant_spec(config, variant)
    if config["tune"]["ch5"]["trial_epochs"] is not None:
        spec["train"]["epochs"] = int(config["tune"]["ch5"]["trial_epochs"])
    return spec


def ch5_tune_settings(config: Mapping) -> dict:
    """What `reap ch5-tune --tune` receives; rollout trials are validation trials, never
    the evaluation ones (the config check keeps their seeds apart)."""
    tune, ev = config["tune"], config["ch5"]["eval"]
    return {
        "n_trials": tune["ch5"]["n_trials"],
        "seed": tune["seed"],
        "pruner": tune["pruner"],
        "objective": tune["ch5"]["objective"],
        "storage": tune["storage"],
        "batch": tune["batch"],
        "rollout_trials": tune["rollout"]["episodes"],
        "rollout_eval_seed": tune["rollout"]["episode_seed"],
        "max_seconds": ev["max_seconds"],
        "num_inference_steps": ev["num_inference_steps"],
    }


def ch5_tuned_variants(config: Mapping) -> list[str]:
    """Variants with a study (named in tune.ch5.space), when tuning is on."""
    if not config["tune"]["enabled"]:
        return []
    return [v for v in config["ch5"]["variants"] if v in config["tune"]["ch5"]["space"]]


def ch5_shard_seed(config: Mapping, shard: int, study: str = "table") -> int:
    """Seed of one demonstration shard, independent of every other shard and of chapter 4.

    ``study`` "scaling" gives the data-scaling study's own shards, distinct from Table 5.1's.
    """
    tag = {"table": 5, "scaling": 55}[study]
    ss = np.random.SeedSequence([int(config["ch5"]["data"]["seed"]), tag, int(shard)])
    return int(ss.generate_state(1, dtype=np.uint32)[0] >> 1)


def ch5_scaling_spec(config: Mapping, variant: str, demonstrations: int) -> dict:
    """A variant's Table 5.1 spec, trained on the first ``demonstrations`` demonstrations
    of the scaling study's data (the config's own parameters: the study is not tuned)."""
    spec = ch5_variant_spec(config, variant)
    spec["train"]["demonstrations"] = int(demonstrations)
    return spec


def semantic_errors(config: Mapping) -> list[str]:
    """Chapter 5's cross-key checks, which a JSON schema cannot express."""
    errors: list[str] = []
    ch5 = config.get("ch5", {}) or {}
    variants = ch5.get("variants", {}) or {}
    for name in variants:
        if name in RESERVED_CH5_NAMES:
            errors.append(f"ch5.variants.{name}: reserved name (a results/ch5/ directory)")
    figure = ch5.get("figure", {}) or {}
    for key in ("variant", "vq_variant", "plain_variant"):
        if key in figure and variants and figure[key] not in variants:
            errors.append(f"ch5.figure.{key}: {figure[key]!r} is not a key of ch5.variants")
    seeds = config.get("seeds", [])
    if "seed" in figure and seeds and figure["seed"] not in seeds:
        errors.append(f"ch5.figure.seed: {figure['seed']!r} is not one of seeds {list(seeds)}")
    space = ((config.get("tune", {}) or {}).get("ch5", {}) or {}).get("space", {}) or {}
    for name in space:
        if variants and name not in variants:
            errors.append(f"tune.ch5.space.{name}: not a key of ch5.variants")
    scaling = ch5.get("scaling", {}) or {}
    for name in scaling.get("variants", []) or []:
        if variants and name not in variants:
            errors.append(f"ch5.scaling.variants: {name!r} is not a key of ch5.variants")
    available = int(scaling.get("shards", 0) or 0) * int(scaling.get("episodes_per_shard", 0) or 0)
    wanted = max(scaling.get("demonstrations", []) or [0])
    if available and wanted > available:
        errors.append(
            f"ch5.scaling.demonstrations: {wanted} asked for, but shards x episodes_per_shard records only {available}"
        )
    rollout = (config.get("tune", {}) or {}).get("rollout", {}) or {}
    if "episode_seed" in rollout and rollout["episode_seed"] == (ch5.get("eval", {}) or {}).get("eval_seed"):
        errors.append("tune.rollout.episode_seed: equals ch5.eval.eval_seed; tuning must not see the evaluation trials")
    from reap.ch5.spec import NOT_A_TRAINING_SETTING

    trains = {"ch5.train": ch5.get("train")} | {f"ch5.variants.{n}.train": e.get("train") for n, e in variants.items()}
    errors += [f"{key}.device: {NOT_A_TRAINING_SETTING}" for key, train in trains.items() if "device" in (train or {})]
    # Architectures are checked by the spec resolution the model builder itself uses, so the
    # config and the CLI accept exactly the same specs; this reports a bad one before any job runs.
    from reap.ch5.architecture import variant_spec

    for name, entry in variants.items():
        try:
            variant_spec(name, {part: entry[part] for part in CH5_MODEL_PARTS if part in entry})
        except (KeyError, ValueError, TypeError) as err:
            errors.append(f"ch5.variants.{name}: {err}")
    return errors
