"""Chapter 6's configuration: the values the Snakemake rules derive from ``config["ch6"]``
(per-approach specs, tuning settings, spiral shards) and the cross-key checks."""

from __future__ import annotations

import copy
from collections.abc import Mapping

from reap.core.config import split_evenly
from reap.core.mappings import deep_merge

CH6_LEARNED = ("vq-rec", "vq-norec", "cnn-c2f")  # trained on the spirals
CH6_DETECTOR = "yolo-vs"  # trained on labelled images
CH6_APPROACHES = ("yolo-vs", "cnn-c2f", "vq-norec", "vq-rec")  # Table 6.2's order


def ch6_approach_spec(config: Mapping, approach: str) -> dict:
    """The JSON spec ``reap ch6-train`` (or ``ch6-train-detector``) receives: the approach's
    own overrides and, for the spiral-trained ones, the shared ``ch6.train``."""
    ch6 = config["ch6"]
    entry = ch6["approaches"][approach]
    train = (
        dict(entry.get("train", {})) if approach == CH6_DETECTOR else deep_merge(ch6["train"], entry.get("train", {}))
    )
    spec = {"model": copy.deepcopy(entry.get("model", {})), "train": train}
    for block in ("loss", "augment"):
        if entry.get(block):
            spec[block] = copy.deepcopy(entry[block])
    return spec


def ch6_tune_spec(config: Mapping, approach: str) -> dict:
    spec = ch6_approach_spec(config, approach)
    if config["tune"]["ch6"]["trial_epochs"] is not None:
        spec["train"]["epochs"] = int(config["tune"]["ch6"]["trial_epochs"])
    return spec


def ch6_tune_settings(config: Mapping) -> dict:
    tune = config["tune"]
    return {
        "n_trials": tune["ch6"]["n_trials"],
        "seed": tune["seed"],
        "pruner": tune["pruner"],
        "storage": tune["storage"],
        "batch": tune["batch"],
    }


def ch6_tuned_approaches(config: Mapping) -> list[str]:
    if not config["tune"]["enabled"]:
        return []
    return [a for a in CH6_LEARNED if a in config["tune"]["ch6"]["space"]]


def ch6_shard_spirals(config: Mapping, shard: int) -> list[int]:
    """Indices of the spirals in one shard: consecutive blocks, the first shards taking the rest."""
    data = config["ch6"]["data"]
    sizes = split_evenly(data["spirals"], data["shards"])
    start = sum(sizes[: int(shard)])
    return list(range(start, start + sizes[int(shard)]))


def semantic_errors(config: Mapping) -> list[str]:
    """Chapter 6's cross-key checks, which a JSON schema cannot express."""
    errors: list[str] = []
    ch6 = config.get("ch6", {}) or {}
    data = ch6.get("data", {}) or {}
    if (
        isinstance(data.get("shards"), int)
        and isinstance(data.get("spirals"), int)
        and data["spirals"] < data["shards"]
    ):
        errors.append(
            f"ch6.data.shards: {data['shards']} shards but only {data['spirals']} spirals "
            "(every shard needs at least one)"
        )
    figure = ch6.get("figure", {}) or {}
    seeds = config.get("seeds", [])
    if "seed" in figure and seeds and figure["seed"] not in seeds:
        errors.append(f"ch6.figure.seed: {figure['seed']!r} is not one of seeds {list(seeds)}")
    if not (ch6.get("approaches") and ch6.get("train")):
        return errors
    # The specs are checked by the code that will read them, so the config accepts exactly
    # what the training commands accept.
    from reap.ch6.spec import resolve_detector_spec, resolve_train_spec
    from reap.ch6.tune import check_space

    for approach in CH6_APPROACHES:
        if approach not in ch6["approaches"]:
            continue
        spec = ch6_approach_spec(config, approach)
        try:
            if approach == CH6_DETECTOR:
                resolve_detector_spec(spec, 0)
            else:
                resolve_train_spec(approach, spec, 0)
        except (KeyError, ValueError, TypeError) as err:
            errors.append(f"ch6.approaches.{approach}: {err}")
    space = ((config.get("tune", {}) or {}).get("ch6", {}) or {}).get("space", {}) or {}
    for approach, approach_space in space.items():
        try:
            check_space(approach, approach_space)
        except (KeyError, ValueError) as err:
            errors.append(f"tune.ch6.space.{approach}: {err}")
    return errors
