"""Pipeline configuration: validation against the JSON schema, and the few derived values
(per-variant training specs, shard sizes and seeds) that the Snakemake rules need.

The workflow validates its config at parse time, so a typo in a key or a wrong type stops
the run before any job starts, with a message that names the full key path, e.g.
``ch4.train.lr: 'abc' is not of type 'number'`` or ``ch4.trian: unknown key``.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from reap.mappings import deep_merge

# Names that would collide with other directories under results/ch4/.
RESERVED_CH4_NAMES = frozenset({"data", "expert_trace"})

CH4_APPROACHES = ("expert_only", "random_expert")
CH4_RANDOMISATIONS = ("partial", "full")
CH4_OBSERVATIONS = ("gray", "depth")
CH4_KINDS = ("expert", "random")


class ConfigError(ValueError):
    """An invalid configuration; ``errors`` holds one ``"<key.path>: <problem>"`` per problem."""

    def __init__(self, errors: Sequence[str]):
        self.errors = list(errors)
        super().__init__("invalid configuration:\n  " + "\n  ".join(self.errors))


def _key_path(parts: Sequence[Any]) -> str:
    out = ""
    for part in parts:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out or "<top level>"


def _join(path: Sequence[Any], key: Any) -> str:
    return _key_path([*path, key])


def _describe(error) -> list[str]:
    """One or more readable messages for one jsonschema error."""
    path = list(error.absolute_path)
    instance = error.instance
    if error.validator == "additionalProperties" and error.validator_value is False:
        known = set(error.schema.get("properties", {}))
        unknown = sorted(k for k in instance if k not in known) if isinstance(instance, Mapping) else []
        if unknown:
            return [f"{_join(path, key)}: unknown key" for key in unknown]
    if error.validator == "required" and isinstance(instance, Mapping):
        missing = [k for k in error.validator_value if k not in instance]
        if missing:
            return [f"{_join(path, key)}: required key is missing" for key in missing]
    if error.validator == "propertyNames":
        return [f"{_key_path(path)}: invalid name {error.instance!r} ({error.message})"]
    return [f"{_key_path(path)}: {error.message}"]


def _leaf_errors(error):
    """Descend through allOf/anyOf wrappers so messages point at the offending key."""
    if error.context:
        for sub in error.context:
            yield from _leaf_errors(sub)
    else:
        yield error


def _resolve(schema: Mapping, root: Mapping) -> Mapping:
    while isinstance(schema, Mapping) and "$ref" in schema:
        ref = schema["$ref"]
        if not ref.startswith("#/"):
            break
        node = root
        for part in ref[2:].split("/"):
            node = node[part]
        schema = node
    return schema


def _parse_scalar(text: str, types: set[str]):
    """``text`` as the first of ``types`` it cleanly parses to, else ``text`` unchanged."""
    t = text.strip()
    if "integer" in types or "number" in types:
        try:
            return int(t)
        except ValueError:
            pass
    if "number" in types:
        try:
            value = float(t)
        except ValueError:
            pass
        else:
            if np.isfinite(value):
                return value
    if "boolean" in types and t.lower() in ("true", "false"):
        return t.lower() == "true"
    if "null" in types and t.lower() in ("null", "~", "none"):
        return None
    return text


def coerce_strings(value: Any, schema: Mapping, root: Mapping | None = None) -> Any:
    """Turn strings into the numbers / booleans the schema asks for, where they parse cleanly.

    Snakemake hands nested ``--config`` values over as strings (``--config
    "ch4={eval: {episodes: 2}}"`` gives ``'2'``); this makes them usable while a string that
    is not a number (``'abc'``) still fails validation with its key path.
    """
    root = schema if root is None else root
    schema = _resolve(schema, root)
    if not isinstance(schema, Mapping):
        return value
    subs = [schema] + [_resolve(s, root) for s in schema.get("allOf", [])]
    if isinstance(value, dict):
        out = {}
        for key, item in value.items():
            sub = next((s["properties"][key] for s in subs if key in s.get("properties", {})), None)
            if sub is None:
                sub = next(
                    (s["additionalProperties"] for s in subs if isinstance(s.get("additionalProperties"), Mapping)),
                    None,
                )
            out[key] = coerce_strings(item, sub, root) if sub is not None else item
        return out
    if isinstance(value, list):
        items = next((s["items"] for s in subs if isinstance(s.get("items"), Mapping)), None)
        return [coerce_strings(v, items, root) for v in value] if items is not None else value
    if isinstance(value, str):
        types: set[str] = set()
        for s in subs:
            t = s.get("type")
            types |= {t} if isinstance(t, str) else set(t or [])
        if "string" not in types and types & {"integer", "number", "boolean", "null"}:
            return _parse_scalar(value, types)
    return value


def load_schema(schema_path: str | Path) -> dict:
    with open(schema_path, encoding="utf-8") as fh:
        return yaml.safe_load(fh)


def _semantic_errors(config: Mapping) -> list[str]:
    """Cross-key checks a JSON schema cannot express."""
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
                    errors.append(
                        f"ch4.variants.{name}.{key}: {spec[key]!r} contradicts the variant name"
                    )
    figure = ch4.get("figure", {}) or {}
    if "variant" in figure and variants and figure["variant"] not in variants:
        errors.append(f"ch4.figure.variant: {figure['variant']!r} is not a key of ch4.variants")
    seeds = config.get("seeds", [])
    if "seed" in figure and seeds and figure["seed"] not in seeds:
        errors.append(f"ch4.figure.seed: {figure['seed']!r} is not one of seeds {list(seeds)}")
    data = ch4.get("data", {}) or {}
    shards = data.get("shards")
    if isinstance(shards, int):
        for kind in CH4_KINDS:
            n = data.get(f"{kind}_episodes")
            if isinstance(n, int) and n < shards:
                errors.append(
                    f"ch4.data.shards: {shards} shards but only {n} {kind} episodes "
                    "(every shard needs at least one)"
                )
    rollout = (config.get("tune", {}) or {}).get("rollout", {}) or {}
    if "episode_seed" in rollout and rollout["episode_seed"] == (ch4.get("eval", {}) or {}).get("episode_seed"):
        errors.append(
            "tune.rollout.episode_seed: equals ch4.eval.episode_seed; tuning must not see the "
            "evaluation episodes"
        )
    return errors + _ch5_semantic_errors(config) + _ch6_semantic_errors(config)


def load_and_validate(config: Mapping, schema_path: str | Path) -> dict:
    """Validate ``config`` against the schema at ``schema_path``; return it as a plain dict.

    Strings where the schema wants numbers or booleans are converted first when they parse
    cleanly (see ``coerce_strings``). Raises ConfigError listing every problem, each prefixed with its full key path.
    """
    import jsonschema

    schema = load_schema(schema_path)
    validator_cls = jsonschema.validators.validator_for(schema)
    validator_cls.check_schema(schema)
    validator = validator_cls(schema)
    config = coerce_strings(copy.deepcopy(dict(config)), schema)

    messages: list[str] = []
    for error in validator.iter_errors(config):
        for leaf in _leaf_errors(error):
            messages.extend(_describe(leaf))
    if not messages:
        messages = _semantic_errors(config)
    if messages:
        raise ConfigError(sorted(dict.fromkeys(messages)))
    return config


def load_config_file(path: str | Path, schema_path: str | Path) -> dict:
    with open(path, encoding="utf-8") as fh:
        return load_and_validate(yaml.safe_load(fh) or {}, schema_path)


# --------------------------------------------------------------------------------------
# Chapter 4 derived values
# --------------------------------------------------------------------------------------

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


def split_evenly(total: int, parts: int) -> list[int]:
    """``total`` items over ``parts`` shards, the first ones taking the remainder."""
    base, rest = divmod(int(total), int(parts))
    return [base + (1 if i < rest else 0) for i in range(int(parts))]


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


# --------------------------------------------------------------------------------------
# Chapter 5 derived values
# --------------------------------------------------------------------------------------

RESERVED_CH5_NAMES = frozenset({"data", "expert_trace", "scaling"})
CH5_MODEL_PARTS = ("encoder", "bottleneck", "head")


def ch5_variant_spec(config: Mapping, variant: str) -> dict:
    """The JSON spec ``reap ch5-train --spec`` receives: this variant's architecture and
    training settings, and nothing of any other variant (so editing one reruns one)."""
    ch5 = config["ch5"]
    entry = ch5["variants"][variant]
    # Parts as {type: ..., ...}, never a bare type name, so tuned parameters such as
    # head.n_bins have a mapping to land in.
    model = {part: {"type": entry[part]} if isinstance(entry[part], str) else copy.deepcopy(entry[part])
             for part in CH5_MODEL_PARTS}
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


def _ch5_semantic_errors(config: Mapping) -> list[str]:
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
        errors.append(f"ch5.scaling.demonstrations: {wanted} asked for, but shards x episodes_per_shard "
                      f"records only {available}")
    rollout = (config.get("tune", {}) or {}).get("rollout", {}) or {}
    if "episode_seed" in rollout and rollout["episode_seed"] == (ch5.get("eval", {}) or {}).get("eval_seed"):
        errors.append("tune.rollout.episode_seed: equals ch5.eval.eval_seed; tuning must not see the "
                      "evaluation trials")
    # Architectures are checked by the model builder itself, so the config and the CLI
    # accept exactly the same specs; this reports a bad one before any job runs.
    from reap.models.ch5 import variant_spec

    for name, entry in variants.items():
        try:
            variant_spec(name, {part: entry[part] for part in CH5_MODEL_PARTS if part in entry})
        except (KeyError, ValueError, TypeError) as err:
            errors.append(f"ch5.variants.{name}: {err}")
    return errors


# --------------------------------------------------------------------------------------
# Chapter 6 derived values
# --------------------------------------------------------------------------------------

CH6_LEARNED = ("vq-rec", "vq-norec", "cnn-c2f")  # trained on the spirals
CH6_DETECTOR = "yolo-vs"                          # trained on labelled images
CH6_APPROACHES = ("yolo-vs", "cnn-c2f", "vq-norec", "vq-rec")  # Table 6.2's order


def ch6_approach_spec(config: Mapping, approach: str) -> dict:
    """The JSON spec ``reap ch6-train`` (or ``ch6-train-detector``) receives: the approach's
    own overrides and, for the spiral-trained ones, the shared ``ch6.train``."""
    ch6 = config["ch6"]
    entry = ch6["approaches"][approach]
    train = dict(entry.get("train", {})) if approach == CH6_DETECTOR else deep_merge(ch6["train"], entry.get("train", {}))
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
    return {"n_trials": tune["ch6"]["n_trials"], "seed": tune["seed"], "pruner": tune["pruner"],
            "storage": tune["storage"]}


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


def _ch6_semantic_errors(config: Mapping) -> list[str]:
    errors: list[str] = []
    ch6 = config.get("ch6", {}) or {}
    data = ch6.get("data", {}) or {}
    if isinstance(data.get("shards"), int) and isinstance(data.get("spirals"), int) and data["spirals"] < data["shards"]:
        errors.append(f"ch6.data.shards: {data['shards']} shards but only {data['spirals']} spirals "
                      "(every shard needs at least one)")
    figure = ch6.get("figure", {}) or {}
    seeds = config.get("seeds", [])
    if "seed" in figure and seeds and figure["seed"] not in seeds:
        errors.append(f"ch6.figure.seed: {figure['seed']!r} is not one of seeds {list(seeds)}")
    if not (ch6.get("approaches") and ch6.get("train")):
        return errors
    # The specs are checked by the code that will read them, so the config accepts exactly
    # what the training commands accept.
    from reap.train.ch6_spec import resolve_detector_spec, resolve_train_spec
    from reap.tune.ch6 import check_space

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
