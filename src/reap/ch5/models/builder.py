"""One builder for every chapter-5 variant: encoder x bottleneck x head, composed from a spec.

The eight architectures of Table 5.1 differ only in three choices, so they are eight
config entries (``DEFAULT_VARIANTS``), not eight classes.  A spec is a plain dict (YAML
friendly); ``resolve_spec`` fills every default in and rejects unknown keys, and the
resolved spec is what a checkpoint stores, so a run's architecture is fully written down.

Spec layout (every key but the three ``type``s is optional)::

    name: ConvVQDense
    encoder:    {type: conv_residual, channels: [20, 10], kernel_size: 3, stride: 2}
             |  {type: resnet18_frozen, weights: null}     # or top-level resnet18_weights
    bottleneck: {type: none} | {type: vq, codebook_size: 128, code_dim: 10, decay: 0.99,
                 beta: 0.25, ...} | {type: variational, kl_weight: 1e-4, ...}
    head:       {type: dense | bet | diffusion, ...head parameters...}
    proprio: [z, yaw, grip]   # proprioception beside the image (reap.sims.xarm.proprio); [] = image only
    action_dim: 5
    image_shape: [3, 56, 84]
    seed: 0            # initialisation, k-means bins, VQ data init, default act() sampling

A string may stand for a part with default parameters: ``encoder: conv_residual``.

Checkpoint format (torch.save dict, loadable with ``weights_only=True``): format,
format_version, spec (resolved), state_dict (includes action statistics, BeT bins and
the VQ codebook), encoder_pretrained, encoder_weights, meta.
"""

from __future__ import annotations

import copy

import torch

from reap.ch5.models.bottlenecks import build_bottleneck
from reap.ch5.models.encoders import IMAGE_SHAPE, build_encoder
from reap.ch5.models.policy import Ch5Policy
from reap.core import checkpoint
from reap.core.checkpoint import atomic_torch_save
from reap.core.mappings import deep_merge
from reap.core.nn.heads import build_head
from reap.core.nn.heads.diffusion import setting_errors as diffusion_setting_errors
from reap.core.seeding import forked_rng
from reap.sims.xarm.proprio import DEFAULT_PROPRIO, check_proprio_keys, proprio_dim

CHECKPOINT_FORMAT = "reap.ch5_policy"
# 2: proprioceptive inputs (spec "proprio", proprio_mean/std buffers)
# 3: Diffusion Policy's prediction_type and data-derived clip range (head.action_bound buffer)
CHECKPOINT_VERSION = 3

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


def build_policy(spec: dict, fit_actions=None, *, load_encoder_weights: bool = True) -> Ch5Policy:
    """Compose the policy a spec describes.

    Initialisation is seeded by ``spec['seed']`` in a forked RNG, so the same spec gives
    the same weights whatever the caller's RNG state.  ``fit_actions`` (normalised
    training actions, (N, A)) fits the head to them right away (BeT's bins, DP's clip range);
    otherwise call ``policy.fit_head_to_actions`` before training.
    """
    spec = resolve_spec(spec)
    c, h, w = spec["image_shape"]
    with forked_rng(spec["seed"]):
        encoder = build_encoder(spec["encoder"], spec["image_shape"], load_encoder_weights)
        was = encoder.training
        encoder.eval()
        with torch.no_grad():
            fmap = encoder(torch.zeros(1, c, h, w)).shape  # (1, C, h', w')
        encoder.train(was)
        bottleneck = build_bottleneck(spec["bottleneck"], int(fmap[1]), spec["seed"])
        emb_dim = int(bottleneck.out_channels) * int(fmap[2]) * int(fmap[3])
        head = build_head(spec["head"], emb_dim + proprio_dim(spec["proprio"]), spec["action_dim"], spec["seed"])
    policy = Ch5Policy(spec, encoder, bottleneck, head)
    policy.embedding_dim = emb_dim
    if fit_actions is not None:
        policy.fit_head_to_actions(fit_actions)
    return policy


# ---------------------------------------------------------------------- checkpoints
def make_checkpoint(policy: Ch5Policy, meta: dict | None = None) -> dict:
    return {
        "format": CHECKPOINT_FORMAT,
        "format_version": CHECKPOINT_VERSION,
        "spec": copy.deepcopy(policy.spec),
        "state_dict": {k: v.detach().cpu().clone() for k, v in policy.state_dict().items()},
        "encoder_pretrained": getattr(policy.encoder, "pretrained", None),
        "encoder_weights": str(getattr(policy.encoder, "weights_source", "")),
        "meta": dict(meta or {}),
    }


def save_checkpoint(path, policy: Ch5Policy, meta: dict | None = None) -> None:
    """Write atomically (tmp file + os.replace), as the chapter-4 checkpoints."""
    atomic_torch_save(make_checkpoint(policy, meta), path)


def load_checkpoint(path) -> dict:
    return checkpoint.load_checkpoint(path, CHECKPOINT_FORMAT, CHECKPOINT_VERSION)


def policy_from_checkpoint(ckpt: dict) -> Ch5Policy:
    """Rebuild in eval mode; the ResNet18 weights come from the checkpoint, not the file."""
    policy = build_policy(ckpt["spec"], load_encoder_weights=False)
    policy.load_state_dict(ckpt["state_dict"])
    if ckpt.get("encoder_pretrained") is not None:
        policy.encoder.pretrained = bool(ckpt["encoder_pretrained"])
        policy.encoder.weights_source = ckpt.get("encoder_weights", "")
    return policy.eval()


def load_policy(path) -> Ch5Policy:
    return policy_from_checkpoint(load_checkpoint(path))
