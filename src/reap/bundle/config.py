"""The deployment stage's configuration (``config["bundle"]``): which trained policies are
bundled, and the cross-key checks a JSON schema cannot express."""

from __future__ import annotations

from collections.abc import Mapping

SUPPORTED_CHAPTERS = ("ch4", "ch5")  # reap.bundle.adapters
BUNDLED_HEADS = ("dense",)  # chapter 5's deterministic heads


def parse_policy_id(policy_id: str) -> tuple[str, str, int]:
    """'<chapter>/<variant>/seed<k>' -> (chapter, variant, k)."""
    chapter, variant, seed = policy_id.split("/")
    return chapter, variant, int(seed.removeprefix("seed"))


def bundle_policies(config: Mapping) -> list[tuple[str, str, int]]:
    return [parse_policy_id(p) for p in config["bundle"]["policies"]]


def semantic_errors(config: Mapping) -> list[str]:
    bundle = config.get("bundle") or {}
    errors = []
    for i, policy_id in enumerate(bundle.get("policies") or []):
        key = f"bundle.policies[{i}]"
        try:
            chapter, variant, seed = parse_policy_id(str(policy_id))
        except ValueError:
            continue  # the schema's pattern names it
        if chapter not in SUPPORTED_CHAPTERS:
            errors.append(f"{key}: {policy_id!r}: bundles are built for {', '.join(SUPPORTED_CHAPTERS)} so far")
            continue
        entry = ((config.get(chapter) or {}).get("variants") or {}).get(variant)
        if entry is None:
            errors.append(f"{key}: {policy_id!r}: {variant!r} is not in {chapter}.variants")
        elif chapter == "ch5" and entry.get("head") not in BUNDLED_HEADS:
            errors.append(
                f"{key}: {policy_id!r}: its {entry.get('head')!r} head samples its actions; "
                f"bundles hold the deterministic heads ({', '.join(BUNDLED_HEADS)})"
            )
        if seed not in (config.get("seeds") or []):
            errors.append(f"{key}: {policy_id!r}: seed {seed} is not in seeds")
    return errors
