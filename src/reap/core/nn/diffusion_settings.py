"""A Diffusion Policy head's sampler, target and clip settings, and their check.

Apart from the head (reap.core.nn.heads.diffusion) so that the config check, which runs when
Snakemake reads the workflow, names a bad setting without importing torch.
"""

from __future__ import annotations

SAMPLERS = ("ddim", "ddpm")
PREDICTION_TYPES = ("epsilon", "sample", "v_prediction")
#: ``clip_sample_range`` that clips at the training data's largest |normalised action|
CLIP_FROM_DATA = "data"


def setting_errors(head: dict) -> list[str]:
    """What is wrong with a diffusion head spec's sampler, target and clip (keys named), so a
    config check reports them before any job runs."""
    errors = []
    if head.get("prediction_type", "epsilon") not in PREDICTION_TYPES:
        errors.append(f"prediction_type: {head['prediction_type']!r} is not one of {list(PREDICTION_TYPES)}")
    if head.get("sampler", "ddim") not in SAMPLERS:
        errors.append(f"sampler: {head['sampler']!r} is not one of {list(SAMPLERS)}")
    try:
        check_clip_sample_range(head.get("clip_sample_range", CLIP_FROM_DATA))
    except ValueError as err:
        errors.append(f"clip_sample_range: {err}")
    return errors


def check_clip_sample_range(value) -> float | str | None:
    """``data``, a positive number or None (see reap.core.nn.heads.diffusion's docstring)."""
    if value is None or value == CLIP_FROM_DATA:
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
        raise ValueError(f"clip_sample_range must be {CLIP_FROM_DATA!r}, a positive number or null, got {value!r}")
    return float(value)
