"""One builder for every chapter-5 variant: encoder x bottleneck x head, composed from a spec.

The eight architectures of Table 5.1 differ only in three choices, so they are eight
config entries (``DEFAULT_VARIANTS``, reap.ch5.architecture), not eight classes.  A spec is a plain dict (YAML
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

from reap.ch5.architecture import resolve_spec
from reap.ch5.models.bottlenecks import build_bottleneck
from reap.ch5.models.encoders import build_encoder
from reap.ch5.models.policy import Ch5Policy
from reap.core import checkpoint
from reap.core.checkpoint import atomic_torch_save
from reap.core.nn.heads import build_head
from reap.core.seeding import forked_rng
from reap.sims.xarm.proprio import proprio_dim

CHECKPOINT_FORMAT = "reap.ch5_policy"
# 2: proprioceptive inputs (spec "proprio", proprio_mean/std buffers)
# 3: Diffusion Policy's prediction_type and data-derived clip range (head.action_bound buffer)
CHECKPOINT_VERSION = 3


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
