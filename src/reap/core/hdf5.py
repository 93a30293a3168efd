"""Demonstration shards in the robomimic HDF5 layout.

    data/                      attrs: total, env_args (JSON), kind (+ a chapter's own)
      demo_0/                  attrs: num_samples, success, episode_seed (+ a chapter's own)
        obs/<key>              (T, ...) one array per observation key
        actions (T, A)  rewards (T,)  dones (T,)      A = 8 in chapter 4, 5 in chapter 5
    mask/successful, mask/failed   demo names (bytes), robomimic's filter keys: a failed
                               demonstration stays in the file, and training reads
                               ``mask/successful`` only

Shards are written to a temporary file beside the target and renamed into place, so an
interrupted job never leaves a file that looks complete.  Readers validate every shard
and name the file when one is corrupt or incomplete.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from pathlib import Path

import h5py
import numpy as np

from reap.core.io import atomic_write

REQUIRED_OBS = ("gray", "depth")
# Camera observations of every chapter: uint8 (T, H, W, C), channel last, as robomimic stores them.
IMAGE_OBS = ("gray", "depth", "rgb")


class DatasetError(RuntimeError):
    """A shard is missing, unreadable or not in the expected layout."""

    def __init__(self, path: str | os.PathLike, reason: str):
        super().__init__(f"{path}: {reason}")
        self.path = str(path)
        self.reason = reason


def open_readable(path: str | os.PathLike) -> h5py.File:
    """``path`` opened read-only; a file that is not HDF5 (or is truncated) is a DatasetError naming it."""
    try:
        return h5py.File(path, "r")
    except OSError as error:
        raise DatasetError(path, f"not a readable HDF5 file ({error})") from None


def write_shard(
    path: str | os.PathLike, episodes: Iterable[dict], env_args: dict, kind: str, attrs: dict | None = None
) -> None:
    """Write episodes (dicts of obs/actions/rewards/dones/success/episode_seed) atomically.

    `episodes` may be any iterable: a generator keeps one episode in memory at a time.
    An episode's optional "attrs" dict and the shard-level `attrs` become HDF5 attributes
    of its demo group and of `data` (numbers, strings or bools); `attrs` is read after
    the last episode, so a generator may still fill it in.  An episode's optional
    "datasets" dict adds arrays beside `actions` in its demo group (e.g. chapter 6's
    `targets`).
    """

    def write(tmp: str) -> None:
        with h5py.File(tmp, "w") as handle:
            data = handle.create_group("data")
            total = 0
            outcome: dict[bool, list[str]] = {True: [], False: []}
            for index, episode in enumerate(episodes):
                demo = data.create_group(f"demo_{index}")
                outcome[bool(episode["success"])].append(demo.name.split("/")[-1])
                obs = demo.create_group("obs")
                for key, value in episode["obs"].items():
                    obs.create_dataset(key, data=np.asarray(value), compression="gzip", compression_opts=4)
                demo.create_dataset("actions", data=np.asarray(episode["actions"], np.float32))
                demo.create_dataset("rewards", data=np.asarray(episode["rewards"], np.float32))
                demo.create_dataset("dones", data=np.asarray(episode["dones"], np.uint8))
                for key, value in episode.get("datasets", {}).items():
                    demo.create_dataset(key, data=np.asarray(value), compression="gzip", compression_opts=4)
                n = len(episode["actions"])
                demo.attrs["num_samples"] = n
                demo.attrs["success"] = bool(episode["success"])
                demo.attrs["episode_seed"] = json.dumps(episode["episode_seed"])
                for key, value in episode.get("attrs", {}).items():
                    demo.attrs[key] = value
                total += n
            data.attrs["total"] = total
            data.attrs["env_args"] = json.dumps(env_args, sort_keys=True)
            data.attrs["kind"] = kind
            for key, value in (attrs or {}).items():
                data.attrs[key] = value
            mask = handle.create_group("mask")
            for key, success in (("successful", True), ("failed", False)):
                mask.create_dataset(key, data=np.array(outcome[success], dtype="S"))

    atomic_write(path, write)


FILTER_KEYS = ("successful", "failed")


def _filtered_names(path, handle, filter_key: str | None) -> set[str] | None:
    """The demo names under ``mask/<filter_key>``; a shard written before masks existed
    falls back to each demo's ``success`` attribute."""
    if filter_key is None:
        return None
    if f"mask/{filter_key}" in handle:
        return {n.decode() if isinstance(n, bytes) else str(n) for n in handle[f"mask/{filter_key}"][()]}
    if filter_key in FILTER_KEYS:
        want = filter_key == "successful"
        return {name for name, demo in handle["data"].items() if bool(demo.attrs["success"]) == want}
    raise DatasetError(path, f"no filter key mask/{filter_key}")


def check_shard(
    path: str | os.PathLike,
    required_obs: tuple[str, ...] = REQUIRED_OBS,
    action_dim: int = 8,
    required_datasets: tuple[str, ...] = (),
) -> None:
    """Raise DatasetError naming `path` unless it is a complete, consistent shard.

    The defaults check chapter 4's layout; other chapters name their own keys, width
    and the per-step datasets beside `actions` they need.
    """
    path = Path(path)
    if not path.is_file():
        raise DatasetError(path, "file does not exist")
    try:
        with h5py.File(path, "r") as handle:
            if "data" not in handle:
                raise DatasetError(path, "no 'data' group (not a robomimic-layout file)")
            data = handle["data"]
            for attr in ("total", "env_args"):
                if attr not in data.attrs:
                    raise DatasetError(path, f"'data' has no '{attr}' attribute")
            total = 0
            for name, demo in data.items():
                n = len(demo["actions"])
                for key in required_obs:
                    if f"obs/{key}" not in demo:
                        raise DatasetError(path, f"{name} has no obs/{key}")
                    if len(demo[f"obs/{key}"]) != n:
                        raise DatasetError(path, f"{name}: obs/{key} has {len(demo[f'obs/{key}'])} rows, actions {n}")
                    if key in IMAGE_OBS and demo[f"obs/{key}"].ndim != 4:
                        raise DatasetError(
                            path,
                            f"{name}: obs/{key} has shape {demo[f'obs/{key}'].shape}, expected (T, H, W, C) "
                            "(a shard written before images had a channel axis: regenerate it)",
                        )
                for key in required_datasets:
                    if key not in demo:
                        raise DatasetError(path, f"{name} has no {key}")
                    if len(demo[key]) != n:
                        raise DatasetError(path, f"{name}: {key} has {len(demo[key])} rows, actions {n}")
                if demo["actions"].shape[1:] != (action_dim,):
                    raise DatasetError(
                        path, f"{name}: actions have shape {demo['actions'].shape}, expected (T, {action_dim})"
                    )
                total += n
            if total != int(data.attrs["total"]):
                raise DatasetError(path, f"samples add up to {total}, 'total' says {int(data.attrs['total'])}")
    except DatasetError:
        raise
    except (OSError, KeyError, ValueError) as error:
        raise DatasetError(path, f"unreadable HDF5 ({error})") from error


def read_episodes(
    path: str | os.PathLike,
    keys: tuple[str, ...] = ("gray", "depth"),
    required_obs: tuple[str, ...] = REQUIRED_OBS,
    action_dim: int = 8,
    datasets: tuple[str, ...] = (),
    filter_key: str | None = None,
) -> list[dict]:
    """The episodes of one shard (those under ``mask/<filter_key>`` when given): obs arrays
    for `keys`, actions and attributes.

    "attrs" holds every attribute of the demo group (those named above included);
    "datasets" the arrays named in `datasets` (which the check then requires).
    """
    check_shard(path, required_obs=required_obs, action_dim=action_dim, required_datasets=datasets)
    episodes = []
    with h5py.File(path, "r") as handle:
        data = handle["data"]
        keep = _filtered_names(path, handle, filter_key)
        for name in sorted(data, key=lambda n: int(n.split("_")[1])):
            if keep is not None and name not in keep:
                continue
            demo = data[name]
            # The check reads the structure only; a damaged compressed chunk shows when it is
            # decompressed here, and is reported with the file and the demo it is in.
            try:
                episodes.append(
                    {
                        "obs": {k: demo[f"obs/{k}"][()] for k in keys if f"obs/{k}" in demo},
                        "actions": demo["actions"][()],
                        "success": bool(demo.attrs["success"]),
                        "episode_seed": json.loads(demo.attrs["episode_seed"]),
                        "attrs": {k: _plain(v) for k, v in demo.attrs.items()},
                        **({"datasets": {k: demo[k][()] for k in datasets}} if datasets else {}),
                    }
                )
            except (OSError, KeyError, ValueError) as error:
                raise DatasetError(path, f"data/{name} is unreadable ({error})") from error
    return episodes


def _plain(value):
    """An HDF5 attribute as a plain Python value."""
    return value.item() if isinstance(value, np.generic) else value


def count_demos(path: str | os.PathLike) -> int:
    with h5py.File(path, "r") as handle:
        return len(handle["data"])


def load_images_actions(paths: list[str], obs_key: str, filter_key: str | None = None) -> dict:
    """Stack every step of every shard: images (N,C,H,W) float32 in [0,1] (the networks' layout;
    the shards hold (T,H,W,C)), actions, episode ids.

    With ``filter_key`` only the demos under ``mask/<filter_key>`` are read; ``excluded``
    counts the others.
    """
    if obs_key not in REQUIRED_OBS:
        raise ValueError(f"obs_key must be one of {REQUIRED_OBS}, got {obs_key!r}")
    images, actions, episode_ids = [], [], []
    episode_counter = excluded = 0
    for path in paths:
        episodes = read_episodes(path, keys=(obs_key,), filter_key=filter_key)
        excluded += count_demos(path) - len(episodes) if filter_key else 0
        for episode in episodes:
            n = len(episode["actions"])
            images.append(episode["obs"][obs_key])
            actions.append(episode["actions"])
            episode_ids.append(np.full(n, episode_counter, np.int64))
            episode_counter += 1
    if not images:
        raise DatasetError(", ".join(map(str, paths)) or "<no files>", "no episodes")
    stacked = np.concatenate(images).transpose(0, 3, 1, 2).astype(np.float32) / 255.0
    return {
        "images": stacked,
        "actions": np.concatenate(actions).astype(np.float32),
        "episode": np.concatenate(episode_ids),
        "excluded": excluded,
    }
