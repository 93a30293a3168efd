"""Chapter-6 training data: spiral pairs -> held-out split -> 5-frame windows -> augmented batches.

Split.  Whole spirals are held out (each spiral is one cluster, so validation measures
generalisation to unseen clusters); with a single spiral the top `val_fraction` of it
(the samples furthest from the grasp pose) is held out instead, so a one-spiral smoke
run still has a validation set.  Windows never cross a segment boundary.

Windows.  The window of sample i is the `history` samples ending at i, oldest first,
padded with the first sample of its segment where fewer exist (as
reap.ch6.servoing.ObservationHistory pads at the start of a trial); its target is
sample i's.  Reversed windows run the other way (i + history - 1 down to i), so the
frame sequence shows the gripper descending towards the grasp point, which is what it
sees while servoing; training draws the direction per window (`reverse_prob`),
validation scores both.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from reap.ch6.data import augment_images, load_spiral_pairs


def load_pairs(paths) -> dict:
    return load_spiral_pairs([str(p) for p in paths])


def split_segments(data: dict, val_fraction: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(segment id per sample, is-validation per segment id)."""
    spiral = data["spiral"]
    n_spirals = int(spiral.max()) + 1
    if n_spirals >= 2:
        n_val = min(n_spirals - 1, max(1, int(round(val_fraction * n_spirals))))
        val = np.zeros(n_spirals, bool)
        val[rng.choice(n_spirals, n_val, replace=False)] = True
        return spiral.copy(), val
    n = len(spiral)
    cut = n - max(1, int(math.ceil(val_fraction * n)))
    if cut < 1:
        raise ValueError(f"a single spiral of {n} pairs cannot be split for validation")
    return (np.arange(n) >= cut).astype(np.int64), np.array([False, True])


def windows(segment: np.ndarray, rows: np.ndarray, history: int, reverse: bool = False) -> np.ndarray:
    """(len(rows), history) sample indices of each row's window (see the module docstring)."""
    rows = np.asarray(rows, np.int64)
    n = len(segment)
    # Segment bounds of each row (segments are contiguous runs).
    change = np.flatnonzero(np.diff(segment)) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [n]]) - 1
    seg_of = np.searchsorted(starts, rows, side="right") - 1
    lo, hi = starts[seg_of], ends[seg_of]
    k = np.arange(history)[None, :]
    if reverse:
        idx = rows[:, None] + (history - 1 - k)
        return np.minimum(idx, hi[:, None])
    idx = rows[:, None] - (history - 1 - k)
    return np.maximum(idx, lo[:, None])


class PairBatches:
    """Batches {images (B, T, 3, H, W), z (B, T), targets (B, 3)} from window index arrays."""

    def __init__(self, data: dict, rows: np.ndarray, segment: np.ndarray, history: int):
        self.rgb, self.z, self.targets = data["rgb"], data["z"], data["targets"]
        self.rows = np.asarray(rows, np.int64)
        self.forward = windows(segment, self.rows, history)
        self.backward = windows(segment, self.rows, history, reverse=True)

    def __len__(self) -> int:
        return len(self.rows)

    def batch(
        self,
        positions: np.ndarray,
        reverse: np.ndarray | None = None,
        augment: dict | None = None,
        rng: np.random.Generator | None = None,
    ) -> dict:
        idx = self.forward[positions]
        if reverse is not None:
            idx = np.where(reverse[:, None], self.backward[positions], idx)
        images = self.rgb[idx]  # (B, T, H, W, 3) uint8
        if augment is not None and augment.get("enabled", True):
            images = augment_images(images, rng, augment["brightness"], augment["contrast"], augment["noise_std"])
            x = torch.from_numpy(images)
        else:
            x = torch.from_numpy(images).float().div_(255.0)
        return {
            "images": x.permute(0, 1, 4, 2, 3).contiguous(),
            "z": torch.from_numpy(self.z[idx]),
            "targets": torch.from_numpy(self.targets[self.rows[positions]]),
        }


def spread(n: int, k: int | None) -> np.ndarray:
    """k evenly spread positions of range(n) (all when k is None or >= n)."""
    if k is None or k >= n:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, int(k)).round().astype(np.int64))
