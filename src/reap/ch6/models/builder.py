"""One builder for the four chapter-6 approaches, keyed by variant name, sizes from config.

    vq-rec    Image Encoder -> VQ (EMA) -> LSTM Target Position Decoder, + Image Decoder
    vq-norec  the same without the Image Decoder (lambda = 0, the decoder is not built)
    cnn-c2f   the coarse-to-fine CNN regressor (Johns 2021), one frame (+ z)
    yolo-vs   the grid detector behind the centring controller (reap.ch6.predictors)

Spec (a plain dict; `resolve_spec` fills the defaults in and rejects unknown keys, and the
resolved spec is what a checkpoint stores)::

    name: vq-rec           kind: vq | cnn | detector
    image_shape: [3, 56, 84]   history: 5   seed: 0
    target_scale: 0.01 (m per output unit)
    z_offset: 0.08, z_scale: 0.04 (m): the networks read (z - z_offset) / z_scale (below)
    encoder: {channels: [20, 10], kernels: [5, 3], stride: 2}
    vq: {codebook_size: 1024, code_dim: 10, decay: 0.99, beta: 0.25, eps: 1.0e-5, init: data,
         restart_below: 0.05}                 # dead-code restart (reap.ch6.models.vq), 0 = off
    decoder: {hidden: [1024, 1024]}           # the LSTM layers
    reconstruction: true   lambda_rec: 1.0    image_decoder: {channels: [20, 3], kernels: [3, 5]}
    cnn: {channels: [32, 64, 64, 64], kernel: 3, stride: 2, hidden: [256], use_z: true}
    detector: {channels: [16, 32, 64, 64, 64], strides: [2, 2, 1, 1, 1], dilations: [1, 1, 1, 2, 2],
               anchor: 16.0, conf_threshold: 0.25, nms_iou: 0.45, box_weight: 5.0}

Only the blocks a kind uses are kept.  Checkpoint: torch.save dict (weights_only
loadable) with format "reap.ch6_model", format_version, spec, state_dict, meta.
"""

from __future__ import annotations

import copy

from reap.ch6.architecture import resolve_spec
from reap.ch6.models.detector import GridDetector
from reap.ch6.models.servo import C2FServoNet, VQServoNet
from reap.core import checkpoint
from reap.core.checkpoint import atomic_torch_save
from reap.core.seeding import forked_rng

CHECKPOINT_FORMAT = "reap.ch6_model"
CHECKPOINT_VERSION = 1


def build_model(spec: dict):
    """The model a spec describes, initialised from spec['seed'] in a forked RNG."""
    spec = resolve_spec(spec)
    cls = {"vq": VQServoNet, "cnn": C2FServoNet, "detector": GridDetector}[spec["kind"]]
    with forked_rng(spec["seed"]):  # CPU and CUDA generators restored: the caller's draws carry on
        return cls(spec)


def save_checkpoint(path, model, meta: dict | None = None) -> None:
    atomic_torch_save(
        {
            "format": CHECKPOINT_FORMAT,
            "format_version": CHECKPOINT_VERSION,
            "spec": copy.deepcopy(model.spec),
            "state_dict": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
            "meta": dict(meta or {}),
        },
        path,
    )


def load_checkpoint(path) -> dict:
    return checkpoint.load_checkpoint(path, CHECKPOINT_FORMAT, CHECKPOINT_VERSION)


def load_model(path):
    """The model in `path`, in eval mode."""
    return model_from_checkpoint(load_checkpoint(path))


def model_from_checkpoint(ckpt: dict):
    """The model a loaded checkpoint holds, in eval mode."""
    spec = dict(ckpt["spec"])
    if spec["kind"] in ("vq", "cnn"):
        # Written before the z reading was centred: those models read z / z_scale.
        spec.setdefault("z_offset", 0.0)
    model = build_model(spec)
    model.load_state_dict(ckpt["state_dict"])
    return model.eval()
