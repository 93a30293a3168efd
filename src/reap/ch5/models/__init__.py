"""Chapter-5 policies: {frozen ResNet18, conv residual} x {none, VQ, variational} x {Dense, BeT, Diffusion}.

``build_policy(spec)`` composes any combination; ``DEFAULT_VARIANTS`` names the eight of
Table 5.1.  Every policy trains with ``loss(batch)``, acts with ``act(obs_history)`` and
exposes ``embed(images)`` for the embedding PCA of Fig 5.9.
"""

from reap.ch5.architecture import DEFAULT_VARIANTS, resolve_spec, variant_spec
from reap.ch5.models.builder import (
    CHECKPOINT_FORMAT,
    build_policy,
    load_checkpoint,
    load_policy,
    make_checkpoint,
    policy_from_checkpoint,
    save_checkpoint,
)
from reap.ch5.models.policy import Ch5Policy, RolloutAgent, count_parameters, inference_latency_ms

__all__ = [
    "CHECKPOINT_FORMAT",
    "DEFAULT_VARIANTS",
    "Ch5Policy",
    "RolloutAgent",
    "build_policy",
    "count_parameters",
    "inference_latency_ms",
    "load_checkpoint",
    "load_policy",
    "make_checkpoint",
    "policy_from_checkpoint",
    "resolve_spec",
    "save_checkpoint",
    "variant_spec",
]
