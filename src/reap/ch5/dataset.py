"""Chapter-5 training data: frames in memory once, windows as index arrays into them.

Every head reads a different slice of a trajectory (Dense one frame and its action, BeT
``window`` frames with one action each, Diffusion Policy two frames and a 16-action
chunk), so a window is stored as indices into the flat frame and action arrays rather
than as copies: at the thesis's ~244,000 steps a copied 16-step window per step would
need 16 times the image memory.

Padding follows each method's reference implementation.  BeT's transformer is causal,
so windows lie wholly inside a trajectory (its first positions already learn to act on a
short history, as ``act`` does at an episode's start).  Diffusion Policy pads like
Chi et al.'s SequenceSampler: ``obs_horizon - 1`` steps before the start (the first frame
repeated, as the rollout agent repeats it) and ``exec_horizon - 1`` after the end (the
last action repeated), so every step is a "current frame" of some window.

Validation holds out whole recorded demonstrations: the 10-13 sub-sampled trajectories
of one demonstration share ``source_episode`` and nearly every image, so splitting by
trajectory would put the same scenes on both sides.  The split is stratified by mock-up,
so the validation figures (and the tuning objective) cover every training mock-up.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from reap.ch5.data import read_ch5_shards
from reap.sims.xarm.proprio import proprio_features


@dataclass
class Ch5Frames:
    """All steps of a set of shards.

    frames (N, 3, H, W) uint8, actions (N, 5) float32 in env units, mockup (N,) int,
    ee_pos (N, 3), ee_yaw (N,), grip (N,) the recorded proprioception (``proprio`` turns
    it into a policy's features), traj (N,) trajectory id; ``starts``/``lengths`` per
    trajectory; ``group`` per trajectory the recorded demonstration it came from, and ``groups`` (shard path,
    source_episode) for each group id, so a split can be reported and looked up.
    """

    frames: np.ndarray
    actions: np.ndarray
    mockup: np.ndarray
    traj: np.ndarray
    starts: np.ndarray
    lengths: np.ndarray
    group: np.ndarray
    groups: list = field(default_factory=list)
    ee_pos: np.ndarray | None = None
    ee_yaw: np.ndarray | None = None
    grip: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.frames.shape[0])

    def proprio(self, keys) -> np.ndarray:
        """(N, P) proprioceptive features of every step (reap.sims.xarm.proprio)."""
        return proprio_features(self.ee_pos, self.ee_yaw, self.grip, keys)

    def group_mockup(self) -> np.ndarray:
        """Mock-up of each recorded demonstration (group id -> mock-up)."""
        out = np.zeros(len(self.groups), np.int64)
        out[self.group] = self.mockup[self.starts]
        return out

    @property
    def n_trajectories(self) -> int:
        return int(len(self.starts))


def load_ch5_frames(paths) -> Ch5Frames:
    """Read every sub-sampled trajectory of the shards (images transposed to CHW once)."""
    frames, actions, mockup, traj, starts, lengths, group = [], [], [], [], [], [], []
    ee_pos, ee_yaw, grip = [], [], []
    groups: dict[tuple[str, int], int] = {}
    offset = 0
    for path in paths:
        for trajectory in read_ch5_shards([str(path)], keys=("rgb", "mockup_id", "ee_pos", "ee_yaw", "grip")):
            rgb = np.asarray(trajectory["obs"]["rgb"])
            act = np.asarray(trajectory["actions"], np.float32)
            if rgb.ndim != 4 or rgb.shape[-1] != 3 or len(rgb) != len(act):
                raise ValueError(f"{path}: trajectory with rgb {rgb.shape} and actions {act.shape}")
            key = (str(path), int(trajectory["attrs"].get("source_episode", 0)))
            gid = groups.setdefault(key, len(groups))
            t = len(act)
            frames.append(np.ascontiguousarray(rgb.transpose(0, 3, 1, 2)))
            actions.append(act)
            mockup.append(np.asarray(trajectory["obs"]["mockup_id"], np.int64).reshape(t))
            ee_pos.append(np.asarray(trajectory["obs"]["ee_pos"], np.float32).reshape(t, 3))
            ee_yaw.append(np.asarray(trajectory["obs"]["ee_yaw"], np.float32).reshape(t))
            grip.append(np.asarray(trajectory["obs"]["grip"], np.float32).reshape(t))
            traj.append(np.full(t, len(starts), np.int64))
            starts.append(offset)
            lengths.append(t)
            group.append(gid)
            offset += t
    if offset == 0:
        raise ValueError(f"no steps in {list(map(str, paths))}")
    return Ch5Frames(
        np.concatenate(frames),
        np.concatenate(actions),
        np.concatenate(mockup),
        np.concatenate(traj),
        np.asarray(starts, np.int64),
        np.asarray(lengths, np.int64),
        np.asarray(group, np.int64),
        list(groups),
        np.concatenate(ee_pos),
        np.concatenate(ee_yaw),
        np.concatenate(grip),
    )


def first_demonstrations(data: Ch5Frames, n: int | None) -> Ch5Frames:
    """The steps of the first ``n`` recorded demonstrations (shard order, then recording order).

    Demonstrations cycle through the training mock-ups, so the first n are spread over
    them evenly: this is what the data-scaling study trains on.  None keeps everything.
    """
    if n is None or int(n) >= len(data.groups):
        return data
    if int(n) < 2:
        raise ValueError(f"need at least 2 demonstrations (one is held out), asked for {n}")
    keep_traj = np.flatnonzero(data.group < int(n))
    steps = np.concatenate([np.arange(data.starts[i], data.starts[i] + data.lengths[i]) for i in keep_traj])
    lengths = data.lengths[keep_traj]
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
    return Ch5Frames(
        data.frames[steps],
        data.actions[steps],
        data.mockup[steps],
        np.repeat(np.arange(len(keep_traj)), lengths),
        starts,
        lengths,
        data.group[keep_traj],
        data.groups[: int(n)],
        data.ee_pos[steps],
        data.ee_yaw[steps],
        data.grip[steps],
    )


def split_by_demonstration(data: Ch5Frames, val_fraction: float, rng: np.random.Generator):
    """Boolean masks over trajectories (train, val), holding out whole demonstrations.

    Stratified by mock-up: of each mock-up's n demonstrations, round(val_fraction * n)
    are held out, at least one when n >= 2 (a mock-up with one demonstration stays in
    training), so validation covers every training mock-up that can spare one.
    """
    ids = np.unique(data.group)
    if len(ids) < 2:
        raise ValueError(f"need at least 2 recorded demonstrations to hold one out, got {len(ids)}")
    of_mockup = data.group_mockup()
    val_ids = []
    for mockup_id in np.unique(of_mockup[ids]):
        mine = ids[of_mockup[ids] == mockup_id]
        if len(mine) < 2:
            continue
        n_val = min(len(mine) - 1, max(1, int(round(val_fraction * len(mine)))))
        val_ids.extend(rng.permutation(mine)[:n_val].tolist())
    if not val_ids:  # one demonstration per mock-up: hold out one demonstration of any
        val_ids = rng.permutation(ids)[:1].tolist()
    val = np.isin(data.group, val_ids)
    return ~val, val


def action_stats(actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-dimension mean and std (float32); a constant dimension keeps std 1."""
    a = np.asarray(actions, np.float64)
    std = a.std(axis=0)
    return a.mean(axis=0).astype(np.float32), np.where(std < 1e-6, 1.0, std).astype(np.float32)


@dataclass(frozen=True)
class WindowShape:
    """How a head slices a trajectory: frames read, actions per window, padding."""

    obs_horizon: int
    action_horizon: int
    pad_before: int = 0
    pad_after: int = 0


def window_shape(policy) -> WindowShape:
    """The windows a policy trains on, from its head (see the module docstring)."""
    head = policy.spec["head"]["type"]
    if head == "diffusion":
        return WindowShape(policy.obs_horizon, policy.action_horizon, policy.obs_horizon - 1, policy.exec_horizon - 1)
    return WindowShape(policy.obs_horizon, policy.action_horizon)


def make_windows(data: Ch5Frames, trajectories: np.ndarray, shape: WindowShape) -> tuple[np.ndarray, np.ndarray]:
    """(obs_idx (M, T_obs), act_idx (M, T_act)) global step indices for the chosen trajectories.

    A window starting at s reads steps s .. s+T-1 of its trajectory, clipped to the
    trajectory (edge padding); starts run from -pad_before to len - T_act + pad_after.
    Trajectories too short for one window are skipped.
    """
    span = max(shape.obs_horizon, shape.action_horizon)
    obs_rows, act_rows = [], []
    for i in np.flatnonzero(trajectories):
        start, length = int(data.starts[i]), int(data.lengths[i])
        first, last = -shape.pad_before, length - span + shape.pad_after
        if last < first:
            continue
        s = np.arange(first, last + 1)[:, None]
        obs_rows.append(start + np.clip(s + np.arange(shape.obs_horizon), 0, length - 1))
        act_rows.append(start + np.clip(s + np.arange(shape.action_horizon), 0, length - 1))
    if not obs_rows:
        return (np.zeros((0, shape.obs_horizon), np.int64), np.zeros((0, shape.action_horizon), np.int64))
    return np.concatenate(obs_rows).astype(np.int64), np.concatenate(act_rows).astype(np.int64)


def spread_subset(n: int, k: int) -> np.ndarray:
    """k indices spread evenly over range(n) (all of them when k >= n): a fixed validation subset."""
    if k <= 0 or k >= n:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, k).round().astype(np.int64))
