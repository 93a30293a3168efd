"""Training windows from a chapter-7a observation file (robomimic layout, ``reap.ch7a.observations``).

Windows are ``reap.core.nn.windows.window_indices``'s: the frames t - T_obs + 1 ... t and
the action chunk from the oldest of them, padded as robomimic's ``SequenceDataset`` pads.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from reap.ch7a.models.policy import CAMERA_KEYS, PROPRIO_KEYS
from reap.ch7a.raw import demo_names
from reap.core.hdf5 import DatasetError, open_readable
from reap.core.nn.windows import window_indices


@dataclass
class Demonstrations:
    images: dict[str, np.ndarray]  # camera -> (N, H, W, 3) uint8, every step of every demo
    proprio: np.ndarray  # (N, 9)
    actions: np.ndarray  # (N, 7)
    starts: np.ndarray  # first row of each demo
    ends: np.ndarray  # one past its last row
    names: list[str]


def load_demonstrations(path: str | Path, filter_key: str | None = "train") -> Demonstrations:
    """The demonstrations of ``mask/<filter_key>`` (all when None), concatenated."""
    path = Path(path)
    with open_readable(path) as f:
        names = demo_names(f["data"]) if "data" in f else []
        if filter_key is not None:
            if f"mask/{filter_key}" not in f:
                raise DatasetError(path, f"no mask/{filter_key} filter key")
            keep = [n.decode() for n in f[f"mask/{filter_key}"][()]]
            names = [n for n in names if n in keep]
        if not names:
            raise DatasetError(path, f"no demonstrations{f' in mask/{filter_key}' if filter_key else ''}")
        images = {cam: [] for cam in CAMERA_KEYS}
        proprio, actions, lengths = [], [], []
        for n in names:
            g = f["data"][n]
            try:
                for cam in CAMERA_KEYS:
                    images[cam].append(g[f"obs/{cam}"][()])
                proprio.append(np.concatenate([g[f"obs/{k}"][()] for k in PROPRIO_KEYS], axis=1))
                actions.append(g["actions"][()])
            except KeyError as error:
                raise DatasetError(path, f"data/{n} lacks {error}") from None
            lengths.append(len(actions[-1]))
    ends = np.cumsum(lengths)
    return Demonstrations(
        images={cam: np.concatenate(v) for cam, v in images.items()},
        proprio=np.concatenate(proprio).astype(np.float32),
        actions=np.concatenate(actions).astype(np.float32),
        starts=ends - np.asarray(lengths),
        ends=ends,
        names=names,
    )


class WindowBatches:
    """Batches {images: {camera: (B, T, 3, H, W) in [0, 1]}, proprio (B, T, 9), actions (B, A, 7)}."""

    def __init__(self, demos: Demonstrations, obs_horizon: int, action_horizon: int):
        self.demos = demos
        self.obs_rows, self.act_rows = window_indices(demos, obs_horizon, action_horizon)
        self.images = {cam: torch.from_numpy(v) for cam, v in demos.images.items()}
        self.proprio = torch.from_numpy(demos.proprio)
        self.actions = torch.from_numpy(demos.actions)

    def __len__(self) -> int:
        return len(self.obs_rows)

    def batch(self, rows) -> dict:
        obs = torch.as_tensor(self.obs_rows[np.asarray(rows)])
        act = torch.as_tensor(self.act_rows[np.asarray(rows)])
        return {
            "images": {cam: v[obs].permute(0, 1, 4, 2, 3).float().div(255.0) for cam, v in self.images.items()},
            "proprio": self.proprio[obs],
            "actions": self.actions[act],
        }
