"""The chapter-5 architectures as specs: plain dicts, their defaults, and Table 5.1's eight.

A spec is encoder x bottleneck x head plus a few top-level settings (the layout:
reap.ch5.models.builder's docstring).  ``resolve_spec`` fills every default in and rejects
unknown keys; ``variant_spec`` gives a named variant's resolved spec.  Apart from the
builder, which makes the torch modules, so that the config check that runs whenever
Snakemake reads the workflow needs no torch.
"""

from __future__ import annotations

import copy

from reap.core.mappings import deep_merge
from reap.core.nn.diffusion_settings import setting_errors as diffusion_setting_errors
from reap.sims.xarm.proprio import DEFAULT_PROPRIO, check_proprio_keys

#: (channels, height, width) of the eye-in-hand camera image the encoders read
IMAGE_SHAPE = (3, 56, 84)

ENCODER_DEFAULTS = {
    "conv_residual": {"channels": [20, 10], "kernel_size": 3, "stride": 2},
    "resnet18_frozen": {"weights": None},
}
BOTTLENECK_DEFAULTS = {
    "none": {},
    "vq": {"codebook_size": 128, "code_dim": 10, "decay": 0.99, "beta": 0.25, "eps": 1e-5, "init": "data"},
    "variational": {"latent_channels": None, "kl_weight": 1e-4},
}
HEAD_DEFAULTS = {
    "dense": {"hidden": [360, 360]},
    "bet": {
        "n_bins": 32,
        "window": 3,
        "n_layer": 4,
        "n_head": 4,
        "n_embd": 128,
        "dropout": 0.1,
        "focal_gamma": 2.0,
        "offset_loss_scale": 1.0,
        "temperature": 1.0,
        "sample": False,
        "kmeans_max_samples": 100_000,
    },
    "diffusion": {
        "obs_horizon": 2,
        "pred_horizon": 16,
        "action_steps": 8,
        "num_train_timesteps": 100,
        "num_inference_steps": None,
        "obs_feature_dim": 256,
        "down_dims": [64, 128, 256],
        "step_embed_dim": 64,
        "kernel_size": 5,
        "n_groups": 8,
        "beta_schedule": "squaredcos_cap_v2",
        "clip_sample_range": "data",
        "sampler": "ddim",
        "prediction_type": "epsilon",
    },
}
TOP_DEFAULTS = {
    "name": None,
    "proprio": list(DEFAULT_PROPRIO),
    "action_dim": 5,
    "image_shape": list(IMAGE_SHAPE),
    "seed": 0,
}

#: Table 5.1, as (encoder, bottleneck, head); sizes are the thesis's through the defaults.
DEFAULT_VARIANTS: dict[str, dict] = {
    "VanillaBeT": {"encoder": "resnet18_frozen", "bottleneck": "none", "head": "bet"},
    "ConvBeT": {"encoder": "conv_residual", "bottleneck": "none", "head": "bet"},
    "ConvVQBeT": {"encoder": "conv_residual", "bottleneck": "vq", "head": "bet"},
    "ConvDP": {"encoder": "conv_residual", "bottleneck": "none", "head": "diffusion"},
    "ConvVQDP": {"encoder": "conv_residual", "bottleneck": "vq", "head": "diffusion"},
    "ConvDense": {"encoder": "conv_residual", "bottleneck": "none", "head": "dense"},
    "ConvVEDense": {"encoder": "conv_residual", "bottleneck": "variational", "head": "dense"},
    "ConvVQDense": {"encoder": "conv_residual", "bottleneck": "vq", "head": "dense"},
}


def _part(value, defaults: dict, what: str) -> dict:
    cfg = {"type": value} if isinstance(value, str) else dict(value or {})
    kind = cfg.get("type")
    if kind not in defaults:
        raise ValueError(f"{what} type must be one of {sorted(defaults)}, got {kind!r}")
    unknown = set(cfg) - set(defaults[kind]) - {"type"}
    if unknown:
        raise ValueError(f"unknown {what} ({kind}) keys: {sorted(unknown)}")
    out = {"type": kind, **copy.deepcopy(defaults[kind])}
    out.update(copy.deepcopy({k: v for k, v in cfg.items() if k != "type"}))
    for k, v in out.items():  # tuples -> lists, so YAML, JSON and weights_only all agree
        if isinstance(v, tuple):
            out[k] = list(v)
    return out


def resolve_spec(spec: dict) -> dict:
    """The full spec with every default filled in; unknown keys are errors (typos)."""
    spec = dict(spec)
    allowed = set(TOP_DEFAULTS) | {"encoder", "bottleneck", "head", "resnet18_weights"}
    unknown = set(spec) - allowed
    if unknown:
        raise ValueError(f"unknown spec keys: {sorted(unknown)}")
    out = {k: copy.deepcopy(spec.get(k, v)) for k, v in TOP_DEFAULTS.items()}
    out["image_shape"] = [int(v) for v in out["image_shape"]]
    out["action_dim"], out["seed"] = int(out["action_dim"]), int(out["seed"])
    if not isinstance(out["proprio"], (list, tuple)):
        raise ValueError(f"proprio must be a list of inputs, got {out['proprio']!r}")
    out["proprio"] = check_proprio_keys(out["proprio"])
    out["encoder"] = _part(spec.get("encoder"), ENCODER_DEFAULTS, "encoder")
    if "resnet18_weights" in spec:
        if out["encoder"]["type"] != "resnet18_frozen" and spec["resnet18_weights"]:
            raise ValueError("resnet18_weights given for a non-ResNet18 encoder")
        if out["encoder"]["type"] == "resnet18_frozen" and spec["resnet18_weights"]:
            out["encoder"]["weights"] = str(spec["resnet18_weights"])
    out["bottleneck"] = _part(spec.get("bottleneck"), BOTTLENECK_DEFAULTS, "bottleneck")
    out["head"] = _part(spec.get("head"), HEAD_DEFAULTS, "head")
    if out["head"]["type"] == "diffusion":
        errors = diffusion_setting_errors(out["head"])
        if errors:
            raise ValueError("diffusion head " + "; ".join(errors))
    return out


def variant_spec(name: str, overrides: dict | None = None) -> dict:
    """Resolved spec of a variant, with config overrides merged in (deeply).

    A Table 5.1 name starts from its entry in DEFAULT_VARIANTS; any other name must bring
    its own encoder, bottleneck and head in ``overrides`` (a new composition from config).
    """
    overrides = overrides or {}
    if name in DEFAULT_VARIANTS:
        base = resolve_spec({"name": name, **DEFAULT_VARIANTS[name]})
    elif all(part in overrides for part in ("encoder", "bottleneck", "head")):
        base = {"name": name}
    else:
        raise KeyError(
            f"unknown chapter-5 variant {name!r}: name one of {list(DEFAULT_VARIANTS)} "
            "or give its encoder, bottleneck and head"
        )
    return resolve_spec(deep_merge(base, overrides))
