"""Chapter-6 data: spiral shards, image augmentation, the expert demo file, the detector's images.

Spiral shard (robomimic layout, `reap.core.hdf5`; one `demo_*` per spiral):

    obs/rgb (T, 56, 84, 3) uint8   obs/z (T,) float32   obs/tcp (T, 3)
    targets (T, 3)   target (grasp point) relative to the gripper, gripper frame, m
    actions (T, 5)   the gantry commands that lead to the next sample
    rewards, dones   (zeros; dones[-1] = 1)
    demo attrs: seed, spiral_index, radius, slope, turns, stride, n_mushrooms, layout (JSON)
    data attrs: kind = "ch6_spiral", control_hz, sim_hz, n_pairs, spirals (JSON)

Spiral i of a shard with seed s is `collect_spiral(s, n_pairs, index=i)`, so shards of
one seed with disjoint index ranges partition one data set, whichever job wrote them.

Expert demo file: the same layout with a single `demo_0` (obs rgb, z, tcp, yaw; targets;
actions; phase codes) and the cut of its manipulation segment as attributes.

Detection set (for the detector baseline): images of random clusters from random gripper
poses, each with the bounding box of every mushroom in view, from pybullet's
segmentation mask (so a box covers what is visible, occlusions and the image border
included).  Boxes are (x_min, y_min, x_max, y_max) in pixels, max exclusive.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import os
import time
from collections.abc import Iterable, Sequence
from pathlib import Path

import h5py
import numpy as np

from reap.ch6.env import IMAGE_HEIGHT, IMAGE_WIDTH, GantryPickConfig, GantryPickEnv, sample_layout
from reap.ch6.replay import manipulation_segment
from reap.ch6.spiral import PAIRS_PER_SPIRAL, SpiralConfig, collect_spiral
from reap.core.hdf5 import DatasetError, check_shard, read_episodes, write_shard
from reap.core.io import atomic_write
from reap.core.seeding import episode_rng

log = logging.getLogger(__name__)

SPIRAL_OBS_KEYS = ("rgb", "z", "tcp")
SPIRAL_DATASETS = ("targets",)
ACTION_DIM = 5
EXPERT_OBS_KEYS = ("rgb", "z", "tcp", "yaw")
EXPERT_DATASETS = ("targets", "phase")
PHASE_CODES = {"servo": 0, "grasp": 1, "twist": 2, "lift": 3, "hold": 4}
DETECTION_KIND = "ch6_detection"


# ----------------------------------------------------------------------------- spirals
def _spiral_episode(spiral: dict) -> dict:
    n = len(spiral["targets"])
    dones = np.zeros(n, np.uint8)
    dones[-1] = 1
    return {
        "obs": {"rgb": spiral["obs"]["rgb"], "z": spiral["obs"]["z"], "tcp": spiral["tcp"]},
        "actions": spiral["actions"],
        "rewards": np.zeros(n, np.float32),
        "dones": dones,
        "success": True,
        "episode_seed": [spiral["seed"], spiral["index"]],
        "datasets": {"targets": spiral["targets"]},
        "attrs": {
            "seed": spiral["seed"],
            "spiral_index": spiral["index"],
            "stride": spiral["stride"],
            "n_mushrooms": spiral["n_mushrooms"],
            "layout": json.dumps(spiral["layout"]),
            **{k: float(v) for k, v in spiral["spiral"].items()},
        },
    }


def generate_spiral_shard(
    out: str | os.PathLike,
    seed: int,
    indices: Sequence[int],
    n_pairs: int = PAIRS_PER_SPIRAL,
    *,
    config: GantryPickConfig | None = None,
    spiral_config: SpiralConfig = SpiralConfig(),
    render: bool = True,
) -> dict:
    """Collect spirals `indices` of `seed` and write them to one shard; return a timing summary."""
    config = config or GantryPickConfig()
    indices = [int(i) for i in indices]
    env = GantryPickEnv(config, render_images=render)
    summary = {"seed": int(seed), "spirals": indices, "n_pairs": int(n_pairs), "samples": 0, "seconds": []}

    def episodes() -> Iterable[dict]:
        for index in indices:
            started = time.perf_counter()
            spiral = collect_spiral(seed, n_pairs, index=index, spiral_config=spiral_config, env=env, render=render)
            summary["seconds"].append(time.perf_counter() - started)
            summary["samples"] += len(spiral["targets"])
            yield _spiral_episode(spiral)

    env_args = {
        "env_name": "GantryPick",
        "type": "reap",
        "env_kwargs": dataclasses.asdict(config),
        "spiral": dataclasses.asdict(spiral_config),
    }
    attrs = {
        "control_hz": float(config.control_hz),
        "sim_hz": int(config.sim_hz),
        "n_pairs": int(n_pairs),
        "spirals": json.dumps(indices),
        "rendered": bool(render),
    }
    try:
        write_shard(out, episodes(), env_args, "ch6_spiral", attrs=attrs)
    finally:
        env.close()
    seconds = summary["seconds"]
    summary["seconds_per_spiral"] = float(np.mean(seconds)) if seconds else 0.0
    summary["pairs_per_second"] = summary["samples"] / max(sum(seconds), 1e-9)
    log.info(
        "wrote %s: %d spirals, %d pairs, %.1f s per spiral",
        out,
        len(indices),
        summary["samples"],
        summary["seconds_per_spiral"],
    )
    return summary


def check_spiral_shard(path: str | os.PathLike) -> None:
    """Raise DatasetError naming `path` unless it is a complete chapter-6 spiral shard."""
    check_shard(path, required_obs=SPIRAL_OBS_KEYS, action_dim=ACTION_DIM, required_datasets=SPIRAL_DATASETS)
    with h5py.File(path, "r") as handle:
        for name, demo in handle["data"].items():
            if demo["obs/rgb"].shape[1:] != (IMAGE_HEIGHT, IMAGE_WIDTH, 3) or demo["targets"].shape[1:] != (3,):
                raise DatasetError(path, f"{name}: rgb {demo['obs/rgb'].shape}, targets {demo['targets'].shape}")


def read_spiral_shards(paths: Sequence[str | os.PathLike], keys: tuple[str, ...] = SPIRAL_OBS_KEYS) -> list[dict]:
    """Every spiral of the shards, in order: obs, targets (under "targets"), actions, attrs."""
    spirals = []
    for path in paths:
        check_spiral_shard(path)
        for episode in read_episodes(
            path, keys=keys, required_obs=SPIRAL_OBS_KEYS, action_dim=ACTION_DIM, datasets=SPIRAL_DATASETS
        ):
            episode["targets"] = episode.pop("datasets")["targets"]
            spirals.append(episode)
    return spirals


def load_spiral_pairs(paths: Sequence[str | os.PathLike]) -> dict:
    """All (image, z, target) pairs stacked: rgb (N, 56, 84, 3) uint8, z (N,), targets (N, 3),
    spiral (N,) (its running number over the shards) and step (N,) (index within it).

    Sequences for the 5-frame decoder are windows of one spiral: never cross a spiral id.
    """
    spirals = read_spiral_shards(paths, keys=("rgb", "z"))
    if not spirals:
        raise DatasetError(", ".join(map(str, paths)) or "<no files>", "no spirals")
    n = [len(s["targets"]) for s in spirals]
    return {
        "rgb": np.concatenate([s["obs"]["rgb"] for s in spirals]),
        "z": np.concatenate([s["obs"]["z"] for s in spirals]).astype(np.float32),
        "targets": np.concatenate([s["targets"] for s in spirals]).astype(np.float32),
        "spiral": np.concatenate([np.full(k, i, np.int64) for i, k in enumerate(n)]),
        "step": np.concatenate([np.arange(k) for k in n]),
    }


# ------------------------------------------------------------------------ augmentation
def augment_images(
    images: np.ndarray,
    rng: np.random.Generator,
    brightness: float = 0.15,
    contrast: float = 0.25,
    noise_std: float = 0.03,
) -> np.ndarray:
    """Brightness, contrast and Gaussian noise (§6.3), one draw per image; float32 in [0, 1].

    `images` is (..., H, W, C) or (..., C, H, W), uint8 (0-255) or float in [0, 1]; the
    leading axis is the batch (all other leading axes, e.g. a frame history, share one
    draw, so a sequence keeps its lighting).  x' = (x - mean) c + mean + b + noise, with
    c ~ U(1 - contrast, 1 + contrast), b ~ U(-brightness, brightness), noise ~ N(0, std).
    The generator makes it a pure function of (images, rng state).
    """
    x = np.asarray(images)
    x = x.astype(np.float32) / 255.0 if x.dtype == np.uint8 else x.astype(np.float32)
    batch = x.shape[0]
    shape = (batch,) + (1,) * (x.ndim - 1)
    c = rng.uniform(1.0 - contrast, 1.0 + contrast, size=batch).astype(np.float32).reshape(shape)
    b = rng.uniform(-brightness, brightness, size=batch).astype(np.float32).reshape(shape)
    mean = x.reshape(batch, -1).mean(axis=1).reshape(shape)
    out = (x - mean) * c + mean + b
    if noise_std:
        out = out + rng.normal(0.0, noise_std, size=x.shape).astype(np.float32)
    return np.clip(out, 0.0, 1.0)


# -------------------------------------------------------------------------- expert demo
def save_expert_demo(path: str | os.PathLike, demo: dict) -> None:
    """Write `record_expert_demo`'s result (images included) as a one-demo shard."""
    n = len(demo["actions"])
    dones = np.zeros(n, np.uint8)
    dones[-1] = 1
    rewards = np.zeros(n, np.float32)
    rewards[-1] = float(demo["success"])
    segment = demo["segment"]
    episode = {
        "obs": {
            "rgb": demo["obs"]["rgb"],
            "z": demo["obs"]["z"],
            "tcp": demo["tcp"][:n],
            "yaw": np.asarray(demo["yaw"][:n], np.float64),
        },
        "actions": demo["actions"],
        "rewards": rewards,
        "dones": dones,
        "success": demo["success"],
        "episode_seed": [demo["seed"], 0],
        "datasets": {"targets": demo["targets"], "phase": np.asarray([PHASE_CODES[p] for p in demo["phase"]], np.int8)},
        "attrs": {
            "cut_index": segment.cut_index,
            "yaw_change_index": segment.yaw_change_index,
            "servo_steps": demo["servo_steps"],
            "seed": demo["seed"],
            "n_mushrooms": demo["n_mushrooms"],
            "layout": json.dumps(demo["layout"]),
            "final_tcp": json.dumps(np.asarray(demo["tcp"][n]).tolist()),
            "final_yaw": float(demo["yaw"][n]),
        },
    }
    write_shard(
        path,
        [episode],
        {"env_name": "GantryPick", "type": "reap"},
        "expert_ch6",
        attrs={"control_hz": float(demo["control_hz"]), "phase_codes": json.dumps(PHASE_CODES)},
    )


def load_expert_demo(path: str | os.PathLike) -> dict:
    """The demo as `record_expert_demo` returned it, its segment re-cut (and checked) from it."""
    episodes = read_episodes(
        path, keys=EXPERT_OBS_KEYS, required_obs=EXPERT_OBS_KEYS, action_dim=ACTION_DIM, datasets=EXPERT_DATASETS
    )
    if len(episodes) != 1:
        raise DatasetError(path, f"an expert demo file holds one demo, found {len(episodes)}")
    with h5py.File(path, "r") as handle:
        control_hz = float(handle["data"].attrs["control_hz"])
    episode = episodes[0]
    attrs, obs = episode["attrs"], episode["obs"]
    names = {code: name for name, code in PHASE_CODES.items()}
    demo = {
        "obs": {"rgb": obs["rgb"], "z": obs["z"]},
        "targets": episode["datasets"]["targets"],
        "tcp": np.vstack([obs["tcp"], np.asarray(json.loads(attrs["final_tcp"]), np.float32)[None]]),
        "yaw": np.append(obs["yaw"], attrs["final_yaw"]),
        "actions": episode["actions"],
        "phase": np.asarray([names[int(c)] for c in episode["datasets"]["phase"]]),
        "control_hz": control_hz,
        "servo_steps": int(attrs["servo_steps"]),
        "success": episode["success"],
        "seed": int(attrs["seed"]),
        "layout": json.loads(attrs["layout"]),
        "n_mushrooms": int(attrs["n_mushrooms"]),
    }
    demo["segment"] = manipulation_segment(demo)
    if (demo["segment"].cut_index, demo["segment"].yaw_change_index) != (attrs["cut_index"], attrs["yaw_change_index"]):
        raise DatasetError(path, "the stored cut does not match the one re-cut from the actions")
    return demo


# ----------------------------------------------------------------------- detection set
@dataclasses.dataclass(frozen=True)
class DetectionViewConfig:
    """Where the labelled images are taken from: above a random cluster, as in servoing."""

    height: tuple[float, float] = (0.01, 0.14)  # m above the target's grasp point
    xy_radius: float = 0.05  # m
    min_pixels: int = 4  # a mushroom showing fewer pixels gets no box


def boxes_from_mask(mask: np.ndarray, bodies: Sequence[int], min_pixels: int = 4) -> list[tuple[int, tuple, int]]:
    """[(position in `bodies`, (x_min, y_min, x_max, y_max), pixels)] for each body visible in `mask`."""
    out = []
    for k, body in enumerate(bodies):
        ys, xs = np.nonzero((mask & ((1 << 24) - 1)) == body)
        if len(xs) >= min_pixels:
            out.append((k, (int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1), len(xs)))
    return out


def render_detection_dataset(
    seed: int,
    n_images: int = 200,
    *,
    config: GantryPickConfig | None = None,
    view: DetectionViewConfig = DetectionViewConfig(),
) -> dict:
    """`n_images` labelled images; image j is a pure function of episode_rng(seed, j).

    Returns images (N, 56, 84, 3) uint8 and, per box: boxes (M, 4) float32, box_image
    (M,), box_target (M,) bool (the box is the cluster's target), box_pixels (M,).
    """
    env = GantryPickEnv(config, render_images=True)
    images, boxes, box_image, box_target, box_pixels = [], [], [], [], []
    try:
        for j in range(int(n_images)):
            rng = episode_rng(seed, j)
            layout = sample_layout(env.config, rng)
            angle = rng.uniform(-math.pi, math.pi)
            radius = view.xy_radius * math.sqrt(rng.uniform())
            height = rng.uniform(*view.height)
            offset = np.array([radius * math.cos(angle), radius * math.sin(angle), height])
            env.reset(options={"layout": layout, "start": offset})
            rgb, mask = env.render_labelled()
            bodies = [env.target] + list(env.neighbours)
            images.append(rgb)
            for k, box, pixels in boxes_from_mask(mask, bodies, view.min_pixels):
                boxes.append(box)
                box_image.append(j)
                box_target.append(k == 0)
                box_pixels.append(pixels)
    finally:
        env.close()
    return {
        "images": np.asarray(images, np.uint8),
        "boxes": np.asarray(boxes, np.float32).reshape(-1, 4),
        "box_image": np.asarray(box_image, np.int32),
        "box_target": np.asarray(box_target, bool),
        "box_pixels": np.asarray(box_pixels, np.int32),
        "seed": int(seed),
    }


def write_detection_dataset(path: str | os.PathLike, seed: int, n_images: int = 200, **kwargs) -> dict:
    """Render and write the labelled set atomically (HDF5: the arrays of render_detection_dataset)."""
    data = render_detection_dataset(seed, n_images, **kwargs)

    def write(tmp: str) -> None:
        with h5py.File(tmp, "w") as handle:
            for key in ("images", "boxes", "box_image", "box_target", "box_pixels"):
                handle.create_dataset(key, data=data[key], compression="gzip", compression_opts=4)
            handle.attrs.update(
                {
                    "kind": DETECTION_KIND,
                    "seed": int(seed),
                    "n_images": int(n_images),
                    "box_format": "x_min y_min x_max y_max (pixels, max exclusive)",
                    "image_size": json.dumps([IMAGE_HEIGHT, IMAGE_WIDTH]),
                }
            )

    atomic_write(path, write)
    return {"n_images": len(data["images"]), "n_boxes": len(data["boxes"])}


def read_detection_dataset(path: str | os.PathLike) -> dict:
    """The labelled set, with `targets_per_image`: a list of (k, 4) box arrays per image."""
    if not Path(path).is_file():
        raise DatasetError(path, "file does not exist")
    try:
        with h5py.File(path, "r") as handle:
            if handle.attrs.get("kind") != DETECTION_KIND:
                raise DatasetError(path, f"not a chapter-6 detection set (kind {handle.attrs.get('kind')!r})")
            data = {key: handle[key][()] for key in ("images", "boxes", "box_image", "box_target", "box_pixels")}
    except (OSError, KeyError) as error:
        raise DatasetError(path, f"unreadable detection set ({error})") from error
    data["boxes_per_image"] = [data["boxes"][data["box_image"] == j] for j in range(len(data["images"]))]
    return data
