"""Loading shards into memory and holding out whole expert episodes for validation.

Validation is split by *episode*, not by frame: consecutive frames of one episode are
nearly identical, so a frame-level split would leak training images into validation and
make the validation loss (the Optuna objective) meaninglessly optimistic.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from reap.ch4.models.conv_vae import IMAGE_SHAPE


@dataclass
class Frames:
    """Images (N,1,61,89) float32 in [0,1], actions (N,8) float32, episode id (N,) int64.

    Episode ids are made unique across files; ``sources[i]`` is the (file, id in file)
    of episode i, so a split can be reported in terms a person can look up.
    """

    images: np.ndarray
    actions: np.ndarray
    episode: np.ndarray
    sources: list = field(default_factory=list)
    excluded: int = 0  # episodes the loader left out (failed demonstrations)

    def __len__(self) -> int:
        return int(self.images.shape[0])

    def subset(self, mask: np.ndarray) -> Frames:
        ids = np.unique(self.episode[mask])
        return Frames(self.images[mask], self.actions[mask], self.episode[mask], [self.sources[i] for i in ids])


def load_frames(paths, obs_key: str, load_fn, filter_key: str | None = None) -> Frames:
    """Load each file with ``load_fn([path], obs_key)`` and renumber episodes globally.

    ``filter_key`` (e.g. "successful") is passed on so that only those demos are read.
    """
    images, actions, episodes, sources = [], [], [], []
    offset = excluded = 0
    for path in paths:
        d = load_fn([str(path)], obs_key, **({"filter_key": filter_key} if filter_key else {}))
        excluded += int(d.get("excluded", 0))
        img = np.asarray(d["images"], dtype=np.float32)
        act = np.asarray(d["actions"], dtype=np.float32)
        ep = np.asarray(d["episode"], dtype=np.int64)
        if img.ndim != 4 or tuple(img.shape[1:]) != IMAGE_SHAPE:
            raise ValueError(f"{path}: images have shape {img.shape}, expected (N, *{IMAGE_SHAPE})")
        if act.shape != (img.shape[0], 8) or ep.shape != (img.shape[0],):
            raise ValueError(f"{path}: actions {act.shape} / episode {ep.shape} do not match {img.shape[0]} images")
        local_ids, inverse = np.unique(ep, return_inverse=True)
        images.append(img)
        actions.append(act)
        episodes.append(inverse.astype(np.int64) + offset)
        sources += [(str(path), int(i)) for i in local_ids]
        offset += len(local_ids)
    if not images or sum(len(i) for i in images) == 0:
        raise ValueError(f"no frames in {list(map(str, paths))}")
    return Frames(np.concatenate(images), np.concatenate(actions), np.concatenate(episodes), sources, excluded)


def split_episodes(episode: np.ndarray, val_fraction: float, rng: np.random.Generator):
    """Boolean masks (train, val) holding out round(val_fraction * episodes), at least one."""
    ids = np.unique(episode)
    if len(ids) < 2:
        raise ValueError(f"need at least 2 expert episodes to hold one out, got {len(ids)}")
    n_val = min(len(ids) - 1, max(1, int(round(val_fraction * len(ids)))))
    val_ids = rng.permutation(ids)[:n_val]
    val = np.isin(episode, val_ids)
    return ~val, val
