"""Pipeline configuration: validation against the JSON schema, then the chapters' own
cross-key checks.  Each chapter's derived values (per-variant training specs, shard sizes
and seeds) live in its ``reap.chN.config``.

The workflow validates its config at parse time, so a typo in a key or a wrong type stops
the run before any job starts, with a message that names the full key path, e.g.
``seeds[0]: 'abc' is not of type 'integer'`` or ``tune.sed: unknown key``.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml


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
    if isinstance(error.schema, Mapping) and error.schema.get("writeOnly"):
        # A value that may hold a secret (a storage URL's password): the key and the rule only.
        rule = {"pattern": "must match", "type": "must be of type", "enum": "must be one of"}.get(
            error.validator, f"fails {error.validator}"
        )
        value = error.validator_value
        shown = value if isinstance(value, str) else repr(value)
        return [f"{_key_path(path)}: {rule} {shown} (the value is not shown: it may hold a password)"]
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
    "tune={seed: 2}"`` gives ``'2'``); this makes them usable while a string that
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


SemanticCheck = Callable[[Mapping], list]


def drop_null_entries(config: dict, maps: Sequence[str]) -> dict:
    """``config`` less the entries set to null in each mapping at a dotted path of ``maps``.

    Snakemake merges a profile into config.yaml key by key, so a profile can add or change a
    variant but not leave one out; null is how it says "not this one" (the smoke profile
    keeps one variant per code path).  Only these mappings: elsewhere null is a value.
    """
    for dotted in maps:
        node: Any = config
        for key in dotted.split("."):
            node = node.get(key) if isinstance(node, Mapping) else None
        if isinstance(node, dict):
            for name in [k for k, v in node.items() if v is None]:
                del node[name]
    return config


def load_and_validate(
    config: Mapping, schema_path: str | Path, checks: Sequence[SemanticCheck] = (), droppable: Sequence[str] = ()
) -> dict:
    """Validate ``config`` against the schema at ``schema_path``; return it as a plain dict.

    First the null entries of the mappings at the dotted paths ``droppable`` are removed
    (``drop_null_entries``).

    Strings where the schema wants numbers or booleans are converted first when they parse
    cleanly (see ``coerce_strings``).  Once the schema holds, each of ``checks`` (the
    chapters' cross-key checks) reports what a schema cannot express.  Raises ConfigError
    listing every problem, each prefixed with its full key path.
    """
    import jsonschema

    schema = load_schema(schema_path)
    validator_cls = jsonschema.validators.validator_for(schema)
    validator_cls.check_schema(schema)
    validator = validator_cls(schema)
    config = coerce_strings(drop_null_entries(copy.deepcopy(dict(config)), droppable), schema)

    messages: list[str] = []
    for error in validator.iter_errors(config):
        for leaf in _leaf_errors(error):
            messages.extend(_describe(leaf))
    if not messages:
        messages = [message for check in checks for message in check(config)]
    if messages:
        raise ConfigError(sorted(dict.fromkeys(messages)))
    return config


def load_config_file(
    path: str | Path, schema_path: str | Path, checks: Sequence[SemanticCheck] = (), droppable: Sequence[str] = ()
) -> dict:
    with open(path, encoding="utf-8") as fh:
        return load_and_validate(yaml.safe_load(fh) or {}, schema_path, checks, droppable)


def split_evenly(total: int, parts: int) -> list[int]:
    """``total`` items over ``parts`` shards, the first ones taking the remainder."""
    base, rest = divmod(int(total), int(parts))
    return [base + (1 if i < rest else 0) for i in range(int(parts))]
