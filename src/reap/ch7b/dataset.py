"""Chapter 7b's training windows: frames, tracked pixels, proprioception and action chunks.

Windows are ``reap.core.nn.windows.window_indices``'s (the frames t - T_obs + 1 .. t,
the first repeated before a trajectory's start, and the action chunk from the oldest of
them, the last action repeated after the end).  The goal is put into the frames once, at
load time, by the pipeline's own ``goal_frames`` (a cross drawn at, or a distance map
around, each frame's tracked pixel), so training sees exactly what a rollout feeds.

Validation holds out whole recorded demonstrations (their sub-sampled trajectories
share ``source_episode`` and nearly every image, as in chapter 5).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from reap.ch7b.data import read_ch7b_shards
from reap.ch7b.goal import normalised_pixel
from reap.ch7b.models import goal_frames
from reap.core.nn.windows import window_indices
from reap.sims.xarm.proprio import proprio_features


@dataclass
class GoalDemonstrations:
    rgb: np.ndarray  # (N, H, W, 3) uint8, every step of every trajectory
    pixels: np.ndarray  # (N, 2) tracked target pixel
    ee_pos: np.ndarray  # (N, 3)
    ee_yaw: np.ndarray  # (N,)
    grip: np.ndarray  # (N,)
    actions: np.ndarray  # (N, 5)
    starts: np.ndarray  # first row of each trajectory
    ends: np.ndarray  # one past its last row
    group: np.ndarray  # per trajectory: the recorded demonstration it came from

    def proprio(self, keys) -> np.ndarray:
        return proprio_features(self.ee_pos, self.ee_yaw, self.grip, keys)

    def subset(self, keep: np.ndarray) -> GoalDemonstrations:
        """The trajectories where ``keep`` (per trajectory) is true."""
        picked = np.flatnonzero(keep)
        rows = np.concatenate([np.arange(self.starts[i], self.ends[i]) for i in picked])
        lengths = self.ends[picked] - self.starts[picked]
        ends = np.cumsum(lengths)
        return GoalDemonstrations(
            self.rgb[rows], self.pixels[rows], self.ee_pos[rows], self.ee_yaw[rows], self.grip[rows],
            self.actions[rows], ends - lengths, ends, self.group[picked],
        )  # fmt: skip


def load_goal_demonstrations(paths) -> GoalDemonstrations:
    parts = {k: [] for k in ("rgb", "pixels", "ee_pos", "ee_yaw", "grip", "actions")}
    lengths, group, groups = [], [], {}
    for path in paths:
        for trajectory in read_ch7b_shards([str(path)]):
            obs, t = trajectory["obs"], len(trajectory["actions"])
            parts["rgb"].append(obs["rgb"])
            parts["pixels"].append(np.asarray(obs["target_px"], np.float32))
            parts["ee_pos"].append(np.asarray(obs["ee_pos"], np.float32).reshape(t, 3))
            parts["ee_yaw"].append(np.asarray(obs["ee_yaw"], np.float32).reshape(t))
            parts["grip"].append(np.asarray(obs["grip"], np.float32).reshape(t))
            parts["actions"].append(np.asarray(trajectory["actions"], np.float32))
            key = (str(path), int(trajectory["attrs"].get("source_episode", 0)))
            group.append(groups.setdefault(key, len(groups)))
            lengths.append(t)
    if not lengths:
        raise ValueError(f"no trajectories in {list(map(str, paths))}")
    ends = np.cumsum(lengths)
    arrays = {k: np.concatenate(v) for k, v in parts.items()}
    return GoalDemonstrations(**arrays, starts=ends - np.asarray(lengths), ends=ends, group=np.asarray(group))


def split_by_demonstration(demos: GoalDemonstrations, valid_fraction: float, rng: np.random.Generator):
    """(train, valid) holding out round(valid_fraction * demonstrations), at least one."""
    ids = np.unique(demos.group)
    if len(ids) < 2:
        raise ValueError(f"need at least 2 recorded demonstrations to hold one out, got {len(ids)}")
    n_val = min(len(ids) - 1, max(1, int(round(valid_fraction * len(ids)))))
    held = np.isin(demos.group, rng.permutation(ids)[:n_val])
    return demos.subset(~held), demos.subset(held)


class GoalWindowBatches:
    """Batches {images (B, T, C, H, W) in [0, 1], pixels (B, T, 2) normalised,
    proprio (B, T, P) features, actions (B, A, 5)} for one pipeline."""

    def __init__(self, demos: GoalDemonstrations, policy):
        self.obs_rows, self.act_rows = window_indices(demos, policy.obs_horizon, policy.action_horizon)
        self.frames = torch.from_numpy(np.ascontiguousarray(goal_frames(demos.rgb, demos.pixels, policy.spec)))
        h, w = demos.rgb.shape[1:3]
        self.pixels = torch.from_numpy(np.stack([normalised_pixel(p, w, h) for p in demos.pixels]))
        self.proprio = torch.from_numpy(demos.proprio(policy.proprio_keys))
        self.actions = torch.from_numpy(demos.actions)

    def __len__(self) -> int:
        return len(self.obs_rows)

    def batch(self, rows) -> dict:
        obs = torch.as_tensor(self.obs_rows[np.asarray(rows)])
        act = torch.as_tensor(self.act_rows[np.asarray(rows)])
        images = self.frames[obs].permute(0, 1, 4, 2, 3).float().div(255.0)
        return {
            "images": images,
            "pixels": self.pixels[obs],
            "proprio": self.proprio[obs],
            "actions": self.actions[act],
        }
