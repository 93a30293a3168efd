"""Chapter 4's configuration: the values the Snakemake rules derive from ``config["ch4"]``
(per-variant specs, data sets, shard sizes and seeds) and the cross-key checks."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from reap.core.config import split_evenly
from reap.core.mappings import deep_merge

# Names that would collide with other directories under results/ch4/.
RESERVED_CH4_NAMES = frozenset({"data", "expert_trace"})

CH4_APPROACHES = ("expert_only", "random_expert")
CH4_RANDOMISATIONS = ("partial", "full")
CH4_OBSERVATIONS = ("gray", "depth")
CH4_KINDS = ("expert", "random")


def ch4_variant_spec(config: Mapping, variant: str) -> dict:
    """The JSON spec ``reap ch4-train --spec`` receives: everything that defines one variant.

    Only this variant's entry and the shared ``ch4.train`` go into it, so editing one variant
    changes one spec and Snakemake reruns only that variant.
    """
    entry = config["ch4"]["variants"][variant]
    train = deep_merge(config["ch4"]["train"], entry.get("train", {}))
    return {
        "approach": entry["approach"],
        "observation": entry["observation"],
        "pretrain_random": entry["approach"] == "random_expert",
        "randomisation": entry["randomisation"],
        "train": train,
    }


def ch4_tune_settings(config: Mapping) -> dict:
    """What `reap ch4-tune --tune` receives: the study's settings, not its search space."""
    tune = config["tune"]
    return {
        "n_trials": tune["ch4"]["n_trials"],
        "seed": tune["seed"],
        "pruner": tune["pruner"],
        "objective": tune["objective"],
        "storage": tune["storage"],
        "batch": tune["batch"],
        "rollout_episodes": tune["rollout"]["episodes"],
        "rollout_episode_seed": tune["rollout"]["episode_seed"],
        "max_steps": tune["rollout"]["max_steps"],
    }


def ch4_tune_spec(config: Mapping, variant: str) -> dict:
    """The spec trials start from: the variant's, with the trial epochs when set."""
    spec = ch4_variant_spec(config, variant)
    if config["tune"]["ch4"]["trial_epochs"] is not None:
        spec["train"]["epochs"] = dict(config["tune"]["ch4"]["trial_epochs"])
    return spec


def ch4_datasets(config: Mapping) -> list[tuple[str, str]]:
    """The (randomisation, kind) data sets some variant trains on, in a stable order."""
    needed = set()
    for entry in config["ch4"]["variants"].values():
        needed.add((entry["randomisation"], "expert"))
        if entry["approach"] == "random_expert":
            needed.add((entry["randomisation"], "random"))
    return sorted(needed, key=lambda rk: (CH4_RANDOMISATIONS.index(rk[0]), CH4_KINDS.index(rk[1])))


def ch4_probe_datasets(config: Mapping) -> list[tuple[str, str]]:
    """The (randomisation, kind) data sets the probe reads beyond those training reads: the
    random trajectories of every probed variant's randomisation, expert_only ones included."""
    needed = set(ch4_datasets(config))
    variants = config["ch4"]["variants"]
    extra = {(variants[v]["randomisation"], "random") for v in config["ch4"]["probe"]["variants"]} - needed
    return sorted(extra, key=lambda rk: CH4_RANDOMISATIONS.index(rk[0]))


def ch4_shard_episodes(config: Mapping, kind: str, shard: int) -> int:
    data = config["ch4"]["data"]
    return split_evenly(data[f"{kind}_episodes"], data["shards"])[int(shard)]


def ch4_shard_seed(config: Mapping, randomisation: str, kind: str, shard: int) -> int:
    """Seed of one data shard: a pure function of (data.seed, randomisation, kind, shard).

    Drawn through numpy's SeedSequence so shard streams are independent of one another and
    of the evaluation episodes' seed.
    """
    ss = np.random.SeedSequence(
        [
            int(config["ch4"]["data"]["seed"]),
            CH4_RANDOMISATIONS.index(randomisation),
            CH4_KINDS.index(kind),
            int(shard),
        ]
    )
    return int(ss.generate_state(1, dtype=np.uint32)[0] >> 1)  # fits a signed 32-bit int


def semantic_errors(config: Mapping) -> list[str]:
    """Chapter 4's cross-key checks, which a JSON schema cannot express."""
    errors: list[str] = []
    ch4 = config.get("ch4", {})
    variants = ch4.get("variants", {}) or {}
    for name, spec in variants.items():
        if name in RESERVED_CH4_NAMES:
            errors.append(f"ch4.variants.{name}: reserved name (a results/ch4/ directory)")
        # A name written as approach-randomisation-observation must say what it holds.
        parts = name.split("-")
        if (
            len(parts) == 3
            and parts[0] in CH4_APPROACHES
            and parts[1] in CH4_RANDOMISATIONS
            and parts[2] in CH4_OBSERVATIONS
            and isinstance(spec, Mapping)
        ):
            for key, value in zip(("approach", "randomisation", "observation"), parts):
                if key in spec and spec[key] != value:
                    errors.append(f"ch4.variants.{name}.{key}: {spec[key]!r} contradicts the variant name")
    figure = ch4.get("figure", {}) or {}
    if "variant" in figure and variants and figure["variant"] not in variants:
        errors.append(f"ch4.figure.variant: {figure['variant']!r} is not a key of ch4.variants")
    seeds = config.get("seeds", [])
    if "seed" in figure and seeds and figure["seed"] not in seeds:
        errors.append(f"ch4.figure.seed: {figure['seed']!r} is not one of seeds {list(seeds)}")
    probe = ch4.get("probe", {}) or {}
    for name in probe.get("variants", []) or []:
        if variants and name not in variants:
            errors.append(f"ch4.probe.variants: {name!r} is not a key of ch4.variants")
    if "seed" in probe and seeds and probe["seed"] not in seeds:
        errors.append(f"ch4.probe.seed: {probe['seed']!r} is not one of seeds {list(seeds)}")
    data = ch4.get("data", {}) or {}
    shards = data.get("shards")
    if isinstance(shards, int):
        for kind in CH4_KINDS:
            n = data.get(f"{kind}_episodes")
            if isinstance(n, int) and n < shards:
                errors.append(
                    f"ch4.data.shards: {shards} shards but only {n} {kind} episodes (every shard needs at least one)"
                )
    rollout = (config.get("tune", {}) or {}).get("rollout", {}) or {}
    if "episode_seed" in rollout and rollout["episode_seed"] == (ch4.get("eval", {}) or {}).get("episode_seed"):
        errors.append(
            "tune.rollout.episode_seed: equals ch4.eval.episode_seed; tuning must not see the evaluation episodes"
        )
    return errors
