"""Checks of an image pipeline's network spec (encoder and head) before any job runs.

Chapters 7a and 7b build their networks from config entries such as
``{encoder: {type: resnet18, norm: group, width: 16}, head: {type: diffusion, ...}}``;
every key past ``type`` is a constructor argument.  A misspelt key would otherwise fail
only inside a training job, hours into a run, so the config check names it up front.
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping

# set by the pipeline from the data and the seed, never by the config
FIXED_ARGUMENTS = {"image_size", "in_channels", "in_dim", "action_dim", "seed", "self"}


def network_spec_errors(where: str, entry: Mapping) -> list[str]:
    """Keys of ``entry``'s encoder and head that their classes do not take, and a diffusion
    head's bad settings, each named from ``where`` (e.g. ``ch7b.pipelines.DP``).  The
    schema has already checked the types and named an unknown ``type``."""
    from reap.core.nn.heads import BeTHead, DiffusionHead
    from reap.core.nn.heads.diffusion import setting_errors as diffusion_setting_errors
    from reap.core.nn.repl import RePLModule
    from reap.core.nn.resnet import ResNet18Encoder

    parts = {
        "encoder": {"resnet18": ResNet18Encoder, "repl": RePLModule},
        "head": {"bet": BeTHead, "diffusion": DiffusionHead},
    }
    errors = []
    for part, kinds in parts.items():
        spec = (entry or {}).get(part) or {}
        cls = kinds.get(spec.get("type"))
        if cls is None:
            continue
        accepted = set(inspect.signature(cls.__init__).parameters) - FIXED_ARGUMENTS
        for key in sorted(set(spec) - {"type"} - accepted):
            errors.append(f"{where}.{part}.{key}: not a parameter of {spec['type']} ({', '.join(sorted(accepted))})")
        if part == "head" and spec.get("type") == "diffusion":
            errors += [f"{where}.head.{e}" for e in diffusion_setting_errors(spec)]
    return errors
