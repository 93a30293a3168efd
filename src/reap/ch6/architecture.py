"""The chapter-6 approaches as specs: plain dicts, their defaults, the four of Table 6.2.

``resolve_spec`` fills the defaults of a spec's kind in and rejects unknown keys;
``variant_spec`` gives an approach's resolved spec (the layout: reap.ch6.models.builder's
docstring).  Apart from the builder, which makes the torch modules, so that the config
check that runs whenever Snakemake reads the workflow needs neither torch nor the simulator.
"""

from __future__ import annotations

import copy

from reap.core.mappings import deep_merge

#: the eye-in-hand camera's image, which every approach reads (reap.ch6.env renders it)
IMAGE_HEIGHT, IMAGE_WIDTH = 56, 84

COMMON = {"name": None, "kind": None, "image_shape": [3, IMAGE_HEIGHT, IMAGE_WIDTH], "seed": 0}
BLOCKS = {
    "encoder": {"channels": [20, 10], "kernels": [5, 3], "stride": 2},
    "vq": {
        "codebook_size": 1024,
        "code_dim": 10,
        "decay": 0.99,
        "beta": 0.25,
        "eps": 1e-5,
        "init": "data",
        "restart_below": 0.05,
    },
    "decoder": {"hidden": [1024, 1024]},
    "image_decoder": {"channels": [20, 3], "kernels": [3, 5]},
    "cnn": {"channels": [32, 64, 64, 64], "kernel": 3, "stride": 2, "hidden": [256], "use_z": True},
    "detector": {
        "channels": [16, 32, 64, 64, 64],
        "strides": [2, 2, 1, 1, 1],
        "dilations": [1, 1, 1, 2, 2],
        "anchor": 16.0,
        "conf_threshold": 0.25,
        "nms_iou": 0.45,
        "box_weight": 5.0,
    },
}
# The z reading standardised over the heights the spirals record: grasp heights of 13-22 mm
# plus up to 130 mm of climb, so a mean near 80 mm and a spread near 40 mm (a uniform
# 130 mm span has a standard deviation of 37.5 mm).  Read raw (z / 0.1 m: 0.13-1.5, never
# centred) the one z input among thousands of image features was not used: the models'
# height predictions were the labels' mean wherever the gripper was (reap.ch6.diagnose).
# Standardised, cnn-c2f reads it; the LSTM models still barely do (README, chapter 6).
Z_OFFSET, Z_SCALE = 0.08, 0.04
KIND_KEYS = {
    "vq": {
        "history": 5,
        "target_scale": 0.01,
        "z_scale": Z_SCALE,
        "z_offset": Z_OFFSET,
        "reconstruction": True,
        "lambda_rec": 1.0,
        "blocks": ("encoder", "vq", "decoder", "image_decoder"),
    },
    "cnn": {"history": 1, "target_scale": 0.01, "z_scale": Z_SCALE, "z_offset": Z_OFFSET, "blocks": ("cnn",)},
    "detector": {"blocks": ("detector",)},
}
VARIANTS = {
    "vq-rec": {"kind": "vq", "reconstruction": True},
    "vq-norec": {"kind": "vq", "reconstruction": False, "lambda_rec": 0.0},
    "cnn-c2f": {"kind": "cnn"},
    "yolo-vs": {"kind": "detector"},
}
LEARNED_VARIANTS = ("vq-rec", "vq-norec", "cnn-c2f")  # trained on the spirals
THESIS_ORDER = ("yolo-vs", "cnn-c2f", "vq-norec", "vq-rec")


def _lists(v):
    return [_lists(x) for x in v] if isinstance(v, (list, tuple)) else v


def resolve_spec(spec: dict) -> dict:
    """Every default filled in for the spec's kind; unknown keys are errors."""
    spec = copy.deepcopy(dict(spec))
    kind = spec.get("kind")
    if kind not in KIND_KEYS:
        raise ValueError(f"spec kind must be one of {sorted(KIND_KEYS)}, got {kind!r}")
    keys = {k: v for k, v in KIND_KEYS[kind].items() if k != "blocks"}
    blocks = KIND_KEYS[kind]["blocks"]
    unknown = set(spec) - set(COMMON) - set(keys) - set(blocks)
    if unknown:
        raise ValueError(f"unknown keys for a {kind} spec: {sorted(unknown)}")
    out = {**copy.deepcopy(COMMON), **copy.deepcopy(keys)}
    for k in list(COMMON) + list(keys):
        if k in spec:
            out[k] = _lists(spec[k])
    for block in blocks:
        given = dict(spec.get(block) or {})
        bad = set(given) - set(BLOCKS[block])
        if bad:
            raise ValueError(f"unknown {block} keys: {sorted(bad)}")
        out[block] = {**copy.deepcopy(BLOCKS[block]), **{k: _lists(v) for k, v in given.items()}}
    out["seed"] = int(out["seed"])
    if kind == "vq" and not out["reconstruction"]:
        if float(out["lambda_rec"]) != 0.0:
            raise ValueError(f"{out['name']}: lambda_rec {out['lambda_rec']} without an image decoder")
        out.pop("image_decoder")
    if kind == "vq" and int(out["history"]) < 1:
        raise ValueError("history must be at least 1")
    return out


def variant_spec(name: str, overrides: dict | None = None) -> dict:
    """Resolved spec of a Table 6.2 approach with overrides merged in (deeply)."""
    if name not in VARIANTS:
        raise KeyError(f"unknown chapter-6 variant {name!r}; known: {list(VARIANTS)}")
    base = {"name": name, **copy.deepcopy(VARIANTS[name])}
    return resolve_spec(deep_merge(base, dict(overrides or {})))
