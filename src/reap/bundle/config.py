"""The deployment stage's configuration (``config["bundle"]``): which trained policies are
bundled, and the cross-key checks a JSON schema cannot express."""

from __future__ import annotations

from collections.abc import Mapping

from reap.ch6.config import CH6_LEARNED  # the target-position models Eq. 6.4 servos on

SUPPORTED_CHAPTERS = ("ch4", "ch5", "ch6")  # reap.bundle.adapters
# where each chapter's config lists what it trains
VARIANT_KEYS = {"ch4": "variants", "ch5": "variants", "ch6": "approaches"}


def parse_policy_id(policy_id: str) -> tuple[str, str, int]:
    """'<chapter>/<variant>/seed<k>' -> (chapter, variant, k)."""
    chapter, variant, seed = policy_id.split("/")
    return chapter, variant, int(seed.removeprefix("seed"))


def bundle_policies(config: Mapping) -> list[tuple[str, str, int]]:
    return [parse_policy_id(p) for p in config["bundle"]["policies"]]


def _unbundled_head(head) -> str | None:
    """Why a chapter-5 head cannot be bundled faithfully (None: it can): decoding that draws
    from torch's generator inside the network, which the runner would not reproduce."""
    head = head if isinstance(head, Mapping) else {"type": head}
    if head.get("type") == "bet" and head.get("sample"):
        return "its BeT head samples its bins (sample: true); bundles hold BeT's argmax decoding"
    if head.get("type") == "diffusion" and head.get("sampler", "ddim") != "ddim":
        return f"its {head.get('sampler')!r} sampler adds noise at every step; bundles hold DDIM's reverse process"
    return None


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
        listed = VARIANT_KEYS[chapter]
        entry = ((config.get(chapter) or {}).get(listed) or {}).get(variant)
        if entry is None:
            errors.append(f"{key}: {policy_id!r}: {variant!r} is not in {chapter}.{listed}")
        elif chapter == "ch6" and variant not in CH6_LEARNED:
            errors.append(
                f"{key}: {policy_id!r}: chapter 6's bundles hold the models Eq. 6.4 servos on "
                f"({', '.join(CH6_LEARNED)}), not the detector baseline"
            )
        elif chapter == "ch5" and (why := _unbundled_head(entry.get("head"))):
            errors.append(f"{key}: {policy_id!r}: {why}")
        if seed not in (config.get("seeds") or []):
            errors.append(f"{key}: {policy_id!r}: seed {seed} is not in seeds")
    return errors
