"""States to observations, as robomimic's ``dataset_states_to_obs`` does.

Either source (downloaded or generated) stores simulator states, not images.  This step
replays every state of every demonstration in robosuite, renders the two cameras and
reads the proprioception, and writes a training file robomimic's own ``SequenceDataset``
reads::

    data/demo_N/obs/agentview_image, robot0_eye_in_hand_image   uint8 (T, H, W, 3), upright
    data/demo_N/obs/robot0_eef_pos (T, 3), robot0_eef_quat (T, 4), robot0_gripper_qpos (T, 2),
                    object (T, D)                                 float
    data/demo_N/{actions, rewards, dones, states}                as in the source
    data.attrs["data_source"]                                     where the demonstrations came from
    mask/train, mask/valid                                        robomimic's split filter keys

Only the stored states are rendered (the cost of this chapter is rendering, ~5 frames/s
with two 84x84 cameras on a 2-core CPU), so a demonstration's frames match its states
exactly.  ``demos`` limits how many source demonstrations are converted (the first N).

``data_source`` is the raw file's record (``reap.ch7a.source``: downloaded, with its URL and
SHA-256, or generated, with its seed) and the number of demonstrations converted; training
and evaluation copy it into their records.
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
from tqdm import tqdm

from reap.ch7a.env import CAMERAS, make_env, reset_to
from reap.ch7a.raw import raw_demo_names, terminal_dones
from reap.ch7a.source import DATA_SOURCE_ATTR, raw_source
from reap.core.hdf5 import DatasetError, open_readable
from reap.core.io import atomic_write
from reap.core.seeding import derived_seed

LOW_DIM_KEYS = ("robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos", "object")
_SPLIT_TAG = 0x5A11


def image_key(camera: str) -> str:
    return f"{camera}_image"


def observation(raw_obs: dict, cameras=CAMERAS) -> dict:
    """The stored observation keys from a robosuite observation dict."""
    out = {image_key(c): np.asarray(raw_obs[image_key(c)], dtype=np.uint8) for c in cameras}
    for key in LOW_DIM_KEYS:
        source = "object-state" if key == "object" else key
        out[key] = np.asarray(raw_obs[source], dtype=np.float32)
    return out


def _source_demos(path: Path, f: h5py.File, demos: int | None) -> list[str]:
    names = raw_demo_names(path, f)
    if "mask/successful" in f:  # a generated file: only the successful demos
        keep = {n.decode() if isinstance(n, bytes) else str(n) for n in f["mask/successful"][()]}
        names = [n for n in names if n in keep]
    if demos is not None:
        if len(names) < demos:
            raise DatasetError(path, f"{len(names)} demonstrations, {demos} asked for")
        names = names[:demos]
    return names


def split_masks(names: list[str], valid_fraction: float, seed: int) -> dict[str, list[str]]:
    """robomimic's train/valid filter keys: a seeded ``valid_fraction`` of the demos (at least one
    when there are two or more) is held out."""
    rng = np.random.default_rng(derived_seed(seed, _SPLIT_TAG))
    n_valid = min(len(names) - 1, max(1, round(valid_fraction * len(names)))) if len(names) > 1 else 0
    valid = set(rng.choice(names, size=n_valid, replace=False).tolist()) if n_valid else set()
    return {"train": [n for n in names if n not in valid], "valid": [n for n in names if n in valid]}


def states_to_obs(
    source: str | Path,
    out: str | Path,
    *,
    image_size: int = 84,
    demos: int | None = None,
    valid_fraction: float = 0.1,
    seed: int = 0,
) -> dict:
    """Render ``source``'s states into the training file ``out``; returns a summary."""
    source = Path(source)
    with open_readable(source) as f:
        names = _source_demos(source, f, demos)
        env_args = json.loads(f["data"].attrs["env_args"])
        env = make_env(env_args, cameras=CAMERAS, image_size=image_size)
        converted: dict[str, dict] = {}
        for name in tqdm(names, desc=f"render {source.name}", unit="demo"):
            g = f["data"][name]
            states = g["states"][()]
            frames = []
            for t, state in enumerate(states):
                raw = reset_to(env, g.attrs["model_file"] if t == 0 else None, state)
                frames.append(observation(raw))
            converted[name] = {
                "obs": {k: np.stack([fr[k] for fr in frames]) for k in frames[0]},
                "states": states,
                "actions": g["actions"][()],
                "rewards": g["rewards"][()] if "rewards" in g else np.zeros(len(states)),
                "dones": g["dones"][()] if "dones" in g else terminal_dones(len(states)),
                "model_file": g.attrs["model_file"],
            }
        env.close()
        source_kind = str(f["data"].attrs.get("source", "robomimic"))
        record = {**raw_source(source, f), "demos": len(names)}
    masks = split_masks(names, valid_fraction, seed)

    def write(tmp: Path) -> None:
        with h5py.File(tmp, "w") as o:
            data = o.create_group("data")
            total = 0
            for i, name in enumerate(names):
                d = converted[name]
                g = data.create_group(f"demo_{i}")
                for key, value in d["obs"].items():
                    g.create_dataset(f"obs/{key}", data=value, compression="gzip" if value.dtype == np.uint8 else None)
                for key in ("states", "actions", "rewards", "dones"):
                    g.create_dataset(key, data=d[key])
                g.attrs["num_samples"] = len(d["actions"])
                g.attrs["model_file"] = d["model_file"]
                g.attrs["source_demo"] = name
                total += len(d["actions"])
            data.attrs["total"] = total
            data.attrs["env_args"] = json.dumps(env_args)
            data.attrs["source"] = source_kind
            data.attrs[DATA_SOURCE_ATTR] = json.dumps(record, sort_keys=True)
            data.attrs["image_size"] = int(image_size)
            renamed = {name: f"demo_{i}" for i, name in enumerate(names)}
            for key, members in masks.items():
                o.create_dataset(f"mask/{key}", data=np.array([renamed[n] for n in members], dtype="S"))

    atomic_write(Path(out), write)
    frames = int(sum(len(d["actions"]) for d in converted.values()))
    return {
        "demos": len(names),
        "train": len(masks["train"]),
        "valid": len(masks["valid"]),
        "source": source_kind,
        "data_source": record,
        "frames": frames,
    }
