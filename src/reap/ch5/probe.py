"""`reap ch5-probe-diffusion`: Diffusion Policy's training recipe on a cheap low-dimensional proxy of chapter 5.

Why a proxy.  Training ConvDP end to end on images takes hours on a CPU, so whether a
poor Table 5.1 row comes from the head's *recipe* (what the denoiser predicts, how many
optimiser steps it gets) or from the image encoder cannot be told from it.  Here the
encoder is replaced by privileged state: per 3 Hz step 7 features (``FEATURES``) that
hold everything the task needs, the target cap's offset from the TCP in the gripper
frame, the TCP height, sin and cos of the yaw and the gripper opening.  The heads are the
project's own (``reap.core.nn.heads``), trained on exactly the demonstrations of the
default profile's shards (same seeds, mock-ups, recording rates and 3 Hz sub-sampling,
recorded without images), split by demonstration as ``reap.ch5.train`` splits them, and
rolled out on the same 20 trials Table 5.1 uses, with the features read from
``env.state()``.  A recipe that fails here fails with a perfect encoder.

What is measured, per recipe and at each optimiser-step checkpoint of one training run:
the held-out executed-action error (``executed_action_error``, normalised units, one
fixed sampling generator), the error of always executing the mean training action (the
floor a head must beat to have learned anything), training seconds per step, and the
closed-loop successes.

BeT rows add what the head's two outputs do on their own (``bet_diagnostics``): how often
the most likely bin is the recorded action's bin, the error of the offset predicted for
that recorded bin, and what the k-means bins can represent at all, the error of executing
the recorded action's nearest bin centre without its offset (the recorded actions through
the binning, replayed open loop).  A head whose bin accuracy stays near the most common
bin's share has not learnt to classify; one whose error stays at the bins-only floor has
not learnt its offsets.

Determinism.  Each recipe starts from ``seed_everything(seed)``, so its numbers do not
depend on which other recipes ran (and the three DP recipes start from the same
weights); evaluation draws only from its own generators, inside ``fork_rng``, so
measuring a checkpoint does not change the training that follows.  Everything except
the ``timing`` blocks is a function of (config, arguments) on the CPU.
"""

from __future__ import annotations

import collections
import dataclasses
import math
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from reap.ch5.config import ch5_shard_seed
from reap.ch5.data import record_demonstration
from reap.ch5.dataset import Ch5Frames, WindowShape, action_stats, make_windows, split_by_demonstration
from reap.ch5.probe_recipes import BET_SETTINGS, DIFFUSION_RECIPES, RECIPES
from reap.ch5.rollout import EVAL_CONTROL_HZ, evaluation_trials
from reap.core.io import atomic_write_text, write_json_atomic
from reap.core.nn.heads import BeTHead, DenseHead, DiffusionHead, executed_action_error, set_inference_steps
from reap.core.rollout import run_episode
from reap.core.seeding import derived_seed, episode_rng, make_generator, seed_everything
from reap.sims.xarm.expert import PickExpert
from reap.sims.xarm.mockups import MOCKUPS
from reap.sims.xarm.pick import XArmPickConfig, XArmPickEnv, world_to_gripper
from reap.sims.xarm.recording import CONTROL_HZ, RECORD_HZ_CHOICES, subsample

DEFAULT_CONFIG = "config/config.yaml"
DEFAULT_OUT = "results/probes/diffusion_lowdim.json"

#: the 7 features of one step, in order (``step_features``)
FEATURES = ("cap_dx", "cap_dy", "cap_dz", "tcp_z", "sin_yaw", "cos_yaw", "grip")
#: what the recorded episode must hold for ``step_features`` (state keys and proprioception)
FEATURE_KEYS = ("cap_centre", "ee_pos", "ee_yaw", "grip")

DEFAULT_RECIPES = DIFFUSION_RECIPES
DEFAULT_STEPS = (200, 1000)
DEFAULT_DOWN_DIMS = (64, 128, 256)

# reap.ch5.train's split tag, so the probe holds out the demonstrations a training run with the
# same seed holds out; the other tags are the probe's own.
_SPLIT_TAG, _ORDER_TAG, _VAL_ACT_TAG = 0x5915, 0x0D5E, 0x9A0BE


# ---------------------------------------------------------------- features ----------------


def step_features(cap_centre, ee_pos, ee_yaw, grip) -> np.ndarray:
    """The 7 features of one step (``FEATURES``), float32.

    Inputs are first rounded to float32, the precision a recording keeps, so a recorded
    step and a live ``env.state()`` of the same instant give bit-identical features; the
    one code path serves training data and the closed loop alike.
    """
    cap = np.asarray(cap_centre, np.float32).reshape(3).astype(np.float64)
    pos = np.asarray(ee_pos, np.float32).reshape(3).astype(np.float64)
    yaw = float(np.asarray(ee_yaw, np.float32).reshape(()))
    opening = float(np.asarray(grip, np.float32).reshape(()))
    offset = world_to_gripper(cap - pos, yaw)  # x, y turn with the gripper, as its camera does
    return np.array([*offset, pos[2], math.sin(yaw), math.cos(yaw), opening], np.float32)


def state_features(state: dict) -> np.ndarray:
    """``step_features`` of a privileged state dict (``XArmPickEnv.state()``, run_episode's ``state``)."""
    return step_features(*(state[key] for key in FEATURE_KEYS))


def trajectory_features(obs: dict) -> np.ndarray:
    """(T, 7) features of a sub-sampled trajectory's recorded ``FEATURE_KEYS``, step by step."""
    return np.stack([step_features(*(obs[key][j] for key in FEATURE_KEYS)) for j in range(len(obs["ee_pos"]))])


# ---------------------------------------------------------------- demonstrations ----------


@dataclasses.dataclass(frozen=True)
class PlannedDemo:
    """One demonstration of a shard, as ``generate_ch5_shard`` draws it."""

    shard: int
    seed: int
    index: int
    mockup_id: int
    record_hz: int
    layout_rng: np.random.Generator


def planned_demonstrations(config: dict) -> Iterator[PlannedDemo]:
    """The default profile's demonstrations in shard order, drawn exactly as ``generate_ch5_shard``
    draws them (layout and rate streams of ``episode_rng(seed, i)``, mock-ups in turn), so the
    probe learns from the trajectories the image pipeline learns from."""
    data = config["ch5"]["data"]
    mockups = [int(m) for m in data["mockups"]]
    for shard in range(int(data["shards"])):
        seed = ch5_shard_seed(config, shard)
        for index in range(int(data["episodes_per_shard"])):
            layout_rng, rate_rng = episode_rng(seed, index).spawn(2)
            record_hz = int(RECORD_HZ_CHOICES[int(rate_rng.integers(len(RECORD_HZ_CHOICES)))])
            yield PlannedDemo(shard, seed, index, mockups[index % len(mockups)], record_hz, layout_rng)


def record_lowdim_demonstration(env: XArmPickEnv, demo: PlannedDemo, expert: PickExpert | None = None) -> dict:
    """One demonstration recorded by the chapter's own ``record_demonstration``.

    ``env`` must not render (``render_images=False``): ``render=True`` then only asks
    run_episode to keep the proprioception (``ee_pos``, ``ee_yaw``, ``grip``) beside the
    privileged state, and the "images" it keeps are black.  Rendering never touches the
    physics or the generators, so the trajectory is the shard's.
    """
    if env.render_images:
        raise ValueError("record the probe's demonstrations with XArmPickEnv(..., render_images=False)")
    episode = record_demonstration(env, demo.mockup_id, demo.layout_rng, demo.record_hz, expert, render=True)
    episode["obs"].pop("rgb", None)
    episode.update(episode_seed=[demo.seed, demo.index], source_episode=demo.index)
    return episode


def lowdim_trajectories(episode: dict, offsets_per_demo: int | None) -> list[dict]:
    """The 3 Hz trajectories the shard keeps of a demonstration, with their features (T, 7)."""
    out = []
    for trajectory in subsample(episode, CONTROL_HZ, offsets_per_demo, obs_keys=FEATURE_KEYS):
        trajectory["features"] = trajectory_features(trajectory["obs"])
        out.append(trajectory)
    return out


@dataclasses.dataclass
class LowDimDemos:
    """The probe's training data: ``data`` indexes steps, trajectories and demonstrations as
    ``reap.ch5.dataset`` does (so its split and window functions apply; it holds no frames),
    ``features`` (N, 7) are the steps' features in env units."""

    data: Ch5Frames
    features: np.ndarray
    record_hz: list[int]
    failed: int


def record_lowdim_demos(config: dict, demos: int | None = None, *, progress: bool = True) -> LowDimDemos:
    """The first ``demos`` successful demonstrations of the profile's shards (all by default).

    Failed demonstrations are left out, as the shards leave them out, so demonstration n
    here is the shard's n-th.  Recording stops once ``demos`` are in hand.
    """
    offsets = config["ch5"]["data"]["offsets_per_demo"] or None
    plan = list(planned_demonstrations(config))
    wanted = len(plan) if demos is None else int(demos)
    if wanted < 2:
        raise ValueError(f"need at least 2 demonstrations (one is held out), asked for {demos}")
    features, actions, mockup, traj, starts, lengths, group = [], [], [], [], [], [], []
    ee_pos, ee_yaw, grip, groups, record_hz = [], [], [], [], []
    failed, offset, shard_env = 0, 0, None
    bar = tqdm(total=min(wanted, len(plan)), desc="probe demos", unit="demo", file=sys.stderr, disable=not progress)
    try:
        for demo in plan:
            if len(groups) >= wanted:
                break
            if shard_env is None or shard_env[0] != demo.shard:  # one env and expert per shard, as a shard job
                if shard_env is not None:
                    shard_env[1].close()
                seed_everything(demo.seed)
                shard_env = (demo.shard, XArmPickEnv(XArmPickConfig(), render_images=False), PickExpert())
            episode = record_lowdim_demonstration(shard_env[1], demo, shard_env[2])
            if not episode["success"]:
                failed += 1
                continue
            gid = len(groups)
            groups.append((f"shard{demo.shard}", demo.index))
            record_hz.append(demo.record_hz)
            for trajectory in lowdim_trajectories(episode, offsets):
                t = len(trajectory["actions"])
                features.append(trajectory["features"])
                actions.append(np.asarray(trajectory["actions"], np.float32))
                mockup.append(np.asarray(trajectory["obs"]["mockup_id"], np.int64))
                ee_pos.append(trajectory["obs"]["ee_pos"].reshape(t, 3))
                ee_yaw.append(trajectory["obs"]["ee_yaw"].reshape(t))
                grip.append(trajectory["obs"]["grip"].reshape(t))
                traj.append(np.full(t, len(starts), np.int64))
                starts.append(offset)
                lengths.append(t)
                group.append(gid)
                offset += t
            bar.update(1)
    finally:
        bar.close()
        if shard_env is not None:
            shard_env[1].close()
    if len(groups) < 2:
        raise ValueError(f"only {len(groups)} successful demonstration(s) recorded; need 2")
    data = Ch5Frames(
        np.zeros((offset, 0), np.uint8),  # no images: the probe's observation is ``features``
        np.concatenate(actions),
        np.concatenate(mockup),
        np.concatenate(traj),
        np.asarray(starts, np.int64),
        np.asarray(lengths, np.int64),
        np.asarray(group, np.int64),
        groups,
        np.concatenate(ee_pos),
        np.concatenate(ee_yaw),
        np.concatenate(grip),
    )
    return LowDimDemos(data, np.concatenate(features), record_hz, failed)


# ---------------------------------------------------------------- heads and data ----------


def build_head(
    recipe: str, *, down_dims: Sequence[int], obs_feature_dim: int, inference_steps: int | None, seed: int = 0
):
    """The recipe's head on the 7 features: Table 5.1's BeT head with the recipe's change, or
    Diffusion Policy with the builder's defaults and the recipe's target."""
    from reap.ch5.architecture import HEAD_DEFAULTS

    _, kind, prediction_type = RECIPES[recipe]
    if kind == "dense":
        return DenseHead(len(FEATURES), 5)
    if kind == "bet":
        return BeTHead(len(FEATURES), 5, **{**HEAD_DEFAULTS["bet"], **BET_SETTINGS[recipe]}, seed=int(seed))
    head = DiffusionHead(
        len(FEATURES),
        5,
        down_dims=tuple(int(d) for d in down_dims),
        obs_feature_dim=int(obs_feature_dim),
        prediction_type=prediction_type,
    )
    set_inference_steps(head, inference_steps)
    return head


def head_window_shape(head) -> WindowShape:
    """``reap.ch5.dataset.window_shape`` for a bare head: DP windows padded like Chi et al.'s sampler."""
    if isinstance(head, DiffusionHead):
        return WindowShape(head.obs_horizon, head.action_horizon, head.obs_horizon - 1, head.exec_horizon - 1)
    return WindowShape(head.obs_horizon, head.action_horizon)


@dataclasses.dataclass
class Normalised:
    """Features and actions z-scored with the training steps' statistics (kept for the closed loop)."""

    features: torch.Tensor
    actions: torch.Tensor
    feature_mean: np.ndarray
    feature_std: np.ndarray
    action_mean: np.ndarray
    action_std: np.ndarray
    train_steps: np.ndarray

    def windows(self, obs_idx: np.ndarray, act_idx: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, T_obs, 7) head inputs and (B, T_act, 5) targets of index windows."""
        return self.features[torch.from_numpy(obs_idx)], self.actions[torch.from_numpy(act_idx)]


def normalise(demos: LowDimDemos, train_traj: np.ndarray) -> Normalised:
    train_steps = np.isin(demos.data.traj, np.flatnonzero(train_traj))
    f_mean, f_std = action_stats(demos.features[train_steps])
    a_mean, a_std = action_stats(demos.data.actions[train_steps])
    return Normalised(
        torch.from_numpy(((demos.features - f_mean) / f_std).astype(np.float32)),
        torch.from_numpy(((demos.data.actions - a_mean) / a_std).astype(np.float32)),
        f_mean,
        f_std,
        a_mean,
        a_std,
        train_steps,
    )


# ---------------------------------------------------------------- measurements ------------


@torch.no_grad()
def heldout_errors(head, norm: Normalised, windows: tuple[np.ndarray, np.ndarray], seed: int, batch: int = 256):
    """(held-out executed-action error, mean-action error) over every held-out window.

    The generator is restarted from the same seed for every call, so checkpoints and
    recipes are scored on the same noise.  The mean action is 0 in normalised units.
    """
    obs_idx, act_idx = windows
    start, steps = head.obs_horizon - 1, head.exec_horizon
    g = make_generator(seed, _VAL_ACT_TAG)
    total, baseline = 0.0, 0.0
    was = head.training
    head.eval()
    try:
        for i in range(0, len(obs_idx), batch):
            emb, actions = norm.windows(obs_idx[i : i + batch], act_idx[i : i + batch])
            total += float(executed_action_error(head, emb, actions, g).sum())
            baseline += float((actions[:, start : start + steps] ** 2).mean(dim=(1, 2)).sum())
    finally:
        head.train(was)
    return total / len(obs_idx), baseline / len(obs_idx)


@torch.no_grad()
def bet_diagnostics(head: BeTHead, norm: Normalised, windows: tuple[np.ndarray, np.ndarray], batch: int = 256) -> dict:
    """A BeT head's bins and offsets scored apart, at the executed (last) position of every
    held-out window, in normalised action units:

    * ``bin_accuracy``: the most likely bin is the recorded action's nearest centre;
    * ``majority_bin_share``: the share of the most common recorded bin (what always
      answering one bin scores);
    * ``offset_error``: mean squared error of the offset predicted for the recorded bin;
    * ``bins_only_error``: mean squared error of the recorded bin's centre alone, what the
      k-means bins represent without offsets (the binned expert's actions).
    """
    obs_idx, act_idx = windows
    correct, offset_sq, bins_only_sq, counts = 0, 0.0, 0.0, np.zeros(head.n_bins, np.int64)
    was = head.training
    head.eval()
    try:
        for i in range(0, len(obs_idx), batch):
            emb, actions = norm.windows(obs_idx[i : i + batch], act_idx[i : i + batch])
            logits, offsets = head._logits_offsets(emb)
            logits, offsets, target = logits[:, -1], offsets[:, -1], actions[:, -1]
            idx, true_offset = head.encode_actions(target)
            rows = torch.arange(len(idx))
            correct += int((logits.argmax(-1) == idx).sum())
            offset_sq += float(((offsets[rows, idx] - true_offset) ** 2).mean(dim=1).sum())
            bins_only_sq += float((true_offset**2).mean(dim=1).sum())
            counts += np.bincount(idx.numpy(), minlength=head.n_bins)
    finally:
        head.train(was)
    n = len(obs_idx)
    return {
        "bin_accuracy": correct / n,
        "majority_bin_share": float(counts.max() / n),
        "offset_error": offset_sq / n,
        "bins_only_error": bins_only_sq / n,
        "n_bins": int(head.n_bins),
    }


class LowDimAgent:
    """run_episode's controller ``(obs, state) -> action`` for a trained head on ``state_features``.

    It reads the privileged state, never the image, and otherwise acts as ``RolloutAgent``
    does: the last ``obs_horizon`` steps' features (the first repeated at the start), a
    new chunk only when the executed actions are used up, the sampling generator
    restarted from ``seed`` at every ``reset()`` (so a trial does not depend on those before it).
    """

    def __init__(self, head, norm: Normalised, seed: int):
        self.head = head.eval()
        self.f_mean, self.f_std = norm.feature_mean, norm.feature_std
        self.a_mean, self.a_std = norm.action_mean, norm.action_std
        self.seed = int(seed)
        self.reset()

    def reset(self) -> None:
        self.history: collections.deque = collections.deque(maxlen=self.head.obs_horizon)
        self.queue: collections.deque = collections.deque()
        self.generator = torch.Generator().manual_seed(self.seed)

    @torch.no_grad()
    def __call__(self, _obs: dict, state: dict) -> np.ndarray:
        self.history.append((state_features(state) - self.f_mean) / self.f_std)
        if not self.queue:
            frames = list(self.history)
            frames = [frames[0]] * (self.head.obs_horizon - len(frames)) + frames
            emb = torch.from_numpy(np.stack(frames).astype(np.float32))[None]
            plan = self.head.predict(emb, self.generator)[0].numpy()
            self.queue.extend((plan * self.a_std + self.a_mean).astype(np.float32))
        return self.queue.popleft()


def closed_loop(
    head, norm: Normalised, *, trials: int, eval_seed: int, max_seconds: float, seed: int, progress: bool = True
) -> list[dict]:
    """Table 5.1's first ``trials`` trials (mock-ups 1..5 in turn, 5 held out) at 3 Hz, without rendering."""
    env = XArmPickEnv(dataclasses.replace(XArmPickConfig(), max_seconds=float(max_seconds)), render_images=False)
    agent = LowDimAgent(head, norm, seed)
    results = []
    try:
        for trial in tqdm(
            evaluation_trials(eval_seed, trials),
            desc="  closed loop",
            unit="trial",
            file=sys.stderr,
            leave=False,
            disable=not progress,
        ):
            agent.reset()
            episode = run_episode(
                env,
                agent,
                trial.rng,
                record_images=False,
                reset_options={"mockup_id": trial.mockup_id, "control_hz": EVAL_CONTROL_HZ},
                obs_keys=(),
                state_keys=(),
                outcome=lambda e: {"bond_broken": not e.rooted},
            )
            results.append(
                {
                    "index": trial.index,
                    "mockup_id": trial.mockup_id,
                    "success": bool(episode["success"]),
                    "steps": int(episode["steps"]),
                    "bond_broken": bool(episode["bond_broken"]),
                }
            )
    finally:
        env.close()
    return results


def per_mockup(results: list[dict]) -> dict:
    return {
        str(m): f"{sum(r['success'] for r in results if r['mockup_id'] == m)}/"
        f"{sum(r['mockup_id'] == m for r in results)}"
        for m in sorted(MOCKUPS)
        if any(r["mockup_id"] == m for r in results)
    }


# ---------------------------------------------------------------- training ----------------


def training_batches(n_windows: int, batch_size: int, seed: int) -> Iterator[torch.Tensor]:
    """Window rows of successive batches: shuffled epochs (a short last batch dropped; fewer
    windows than a batch: all of them), from the probe's own order generator."""
    g = make_generator(seed, _ORDER_TAG)
    while True:
        order = torch.randperm(n_windows, generator=g)
        if n_windows <= batch_size:
            yield order
            continue
        for i in range(0, n_windows - batch_size + 1, batch_size):
            yield order[i : i + batch_size]


def train_recipe(
    recipe: str,
    demos: LowDimDemos,
    norm: Normalised,
    split: tuple[np.ndarray, np.ndarray],
    *,
    steps: Sequence[int],
    seed: int,
    batch_size: int,
    lr: float,
    down_dims: Sequence[int],
    obs_feature_dim: int,
    inference_steps: int | None,
    measure: Callable[[object, Normalised], dict],
    progress: bool = True,
) -> list[dict]:
    """Train one recipe up to max(steps), measuring at every checkpoint; one row per checkpoint."""
    label, kind, prediction_type = RECIPES[recipe]
    checkpoints = sorted({int(s) for s in steps})
    seed_everything(seed)  # the recipe's init and noise, whatever ran before
    head = build_head(
        recipe, down_dims=down_dims, obs_feature_dim=obs_feature_dim, inference_steps=inference_steps, seed=seed
    )
    head.fit_actions(norm.actions[torch.from_numpy(norm.train_steps)])
    shape = head_window_shape(head)
    train_w = make_windows(demos.data, split[0], shape)
    val_w = make_windows(demos.data, split[1], shape)
    if len(train_w[0]) == 0 or len(val_w[0]) == 0:
        raise ValueError(f"{recipe}: no {'training' if len(train_w[0]) == 0 else 'held-out'} windows")
    optimiser = torch.optim.Adam(head.parameters(), lr=float(lr))
    batches = training_batches(len(train_w[0]), int(batch_size), seed)
    rows, done, train_seconds, losses = [], 0, 0.0, []
    head.train()
    with tqdm(total=checkpoints[-1], desc=f"train {recipe}", unit="step", file=sys.stderr, disable=not progress) as bar:
        for checkpoint in checkpoints:
            t0 = time.perf_counter()
            while done < checkpoint:
                picked = next(batches).numpy()
                emb, actions = norm.windows(train_w[0][picked], train_w[1][picked])
                loss, _ = head.loss(emb, actions)
                optimiser.zero_grad(set_to_none=True)
                loss.backward()
                optimiser.step()
                losses.append(float(loss.detach()))
                done += 1
                bar.update(1)
            train_seconds += time.perf_counter() - t0
            with torch.random.fork_rng(devices=[]):
                t1 = time.perf_counter()
                err, base = heldout_errors(head, norm, val_w, seed)
                bet = bet_diagnostics(head, norm, val_w) if isinstance(head, BeTHead) else None
                t2 = time.perf_counter()
                measured = measure(head, norm)
                t3 = time.perf_counter()
            head.train()
            successes = sum(r["success"] for r in measured["results"])
            bar.set_postfix(heldout=f"{err:.3f}", closed_loop=f"{successes}/{len(measured['results'])}")
            rows.append(
                {
                    "recipe": recipe,
                    "label": label,
                    "head": kind,
                    "prediction_type": prediction_type,
                    "steps": checkpoint,
                    "heldout_error": err,
                    "mean_action_error": base,
                    "bet": bet,
                    "train_loss": float(np.mean(losses[-max(1, min(50, len(losses))) :])),
                    "successes": int(successes),
                    "trials": len(measured["results"]),
                    "per_mockup": per_mockup(measured["results"]),
                    "trial_results": measured["results"],
                    "n_train_windows": int(len(train_w[0])),
                    "n_heldout_windows": int(len(val_w[0])),
                    "parameters": int(sum(p.numel() for p in head.parameters())),
                    "timing": {
                        "train_seconds": train_seconds,
                        "seconds_per_step": train_seconds / checkpoint,
                        "heldout_seconds": t2 - t1,
                        "closed_loop_seconds": t3 - t2,
                    },
                }
            )
    return rows


# ---------------------------------------------------------------- the probe ---------------


def load_probe_config(path: str | Path) -> dict:
    """The profile, validated as the workflow validates it (schema beside the config, else the repo's)."""
    from reap.chapters import load_profile

    return load_profile(path)


def run_probe(
    config_path: str | Path = DEFAULT_CONFIG,
    out: str | Path = DEFAULT_OUT,
    *,
    demos: int | None = None,
    steps: Sequence[int] = DEFAULT_STEPS,
    recipes: Sequence[str] = DEFAULT_RECIPES,
    trials: int = 20,
    down_dims: Sequence[int] = DEFAULT_DOWN_DIMS,
    obs_feature_dim: int = 256,
    seed: int = 0,
    batch_size: int = 64,
    lr: float = 1e-3,
    val_fraction: float = 0.1,
    inference_steps: int | None = None,
    max_seconds: float | None = None,
    eval_seed: int | None = None,
    threads: int = 1,
    progress: bool = True,
) -> dict:
    """Record, train every recipe, measure each checkpoint; write ``out`` (JSON) and its ``.md`` table.

    ``inference_steps``, ``max_seconds`` and ``eval_seed`` default to the profile's
    ``ch5.eval`` (16 DDIM steps, 30 s, 5150): the closed loop is Table 5.1's.
    """
    wall0 = time.perf_counter()
    unknown = [r for r in recipes if r not in RECIPES]
    if unknown:
        raise ValueError(f"unknown recipes {unknown}; choose from {list(RECIPES)}")
    if not steps or min(int(s) for s in steps) < 1:
        raise ValueError(f"steps must be positive, got {list(steps)}")
    torch.set_num_threads(int(threads))
    config = load_probe_config(config_path)
    ev = config["ch5"]["eval"]
    inference_steps = int(ev["num_inference_steps"] if inference_steps is None else inference_steps)
    max_seconds = float(ev["max_seconds"] if max_seconds is None else max_seconds)
    eval_seed = int(ev["eval_seed"] if eval_seed is None else eval_seed)

    t0 = time.perf_counter()
    recorded = record_lowdim_demos(config, demos, progress=progress)
    record_seconds = time.perf_counter() - t0
    data = recorded.data
    split = split_by_demonstration(data, float(val_fraction), np.random.default_rng(derived_seed(seed, _SPLIT_TAG)))
    norm = normalise(recorded, split[0])

    def measure(head, norm_):
        return {
            "results": closed_loop(
                head, norm_, trials=trials, eval_seed=eval_seed, max_seconds=max_seconds, seed=seed, progress=progress
            )
        }

    rows = []
    for recipe in recipes:
        rows.extend(
            train_recipe(
                recipe,
                recorded,
                norm,
                split,
                steps=steps,
                seed=seed,
                batch_size=batch_size,
                lr=lr,
                down_dims=down_dims,
                obs_feature_dim=obs_feature_dim,
                inference_steps=inference_steps,
                measure=measure,
                progress=progress,
            )
        )
    held_out = sorted({int(g) for g in data.group[split[1]]})
    result = {
        "probe": "ch5-diffusion-lowdim",
        "config": str(config_path),
        "seed": int(seed),
        "settings": {
            "recipes": list(recipes),
            "steps": sorted({int(s) for s in steps}),
            "batch_size": int(batch_size),
            "lr": float(lr),
            "optimiser": "adam",
            "down_dims": [int(d) for d in down_dims],
            "obs_feature_dim": int(obs_feature_dim),
            "num_inference_steps": inference_steps,
            "trials": int(trials),
            "eval_seed": eval_seed,
            "max_seconds": max_seconds,
            "control_hz": EVAL_CONTROL_HZ,
            "val_fraction": float(val_fraction),
            "threads": int(threads),
            "features": list(FEATURES),
        },
        "data": {
            "n_demonstrations": len(data.groups),
            "failed_demonstrations": int(recorded.failed),
            "n_trajectories": data.n_trajectories,
            "n_steps": len(data),
            "heldout_demonstrations": [list(data.groups[g]) for g in held_out],
            "n_train_steps": int(norm.train_steps.sum()),
            "action_mean": norm.action_mean.tolist(),
            "action_std": norm.action_std.tolist(),
            "feature_mean": norm.feature_mean.tolist(),
            "feature_std": norm.feature_std.tolist(),
        },
        "rows": rows,
    }
    result["timing"] = {"record_seconds": record_seconds, "wall_seconds": time.perf_counter() - wall0}
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out, result)
    atomic_write_text(out.with_suffix(".md"), markdown_table(result))
    return result


def markdown_table(result: dict) -> str:
    """One row per recipe x checkpoint: held-out error, closed loop, seconds per step."""
    s, d = result["settings"], result["data"]
    title = (
        f"Low-dimensional recipe probe ({d['n_demonstrations']} demonstrations, "
        f"{len(d['heldout_demonstrations'])} held out; U-Net {tuple(s['down_dims'])}, obs features "
        f"{s['obs_feature_dim']}; Adam lr {s['lr']:g}, batch {s['batch_size']}; "
        f"{s['num_inference_steps']} DDIM steps; {s['trials']} trials, eval seed {s['eval_seed']}, "
        f"{s['max_seconds']:g} s; seed {result['seed']}, {s['threads']} thread(s))"
    )
    lines = [
        title,
        "",
        (
            "| head, recipe | optimiser steps | held-out executed-action error | closed loop | s / step "
            "| BeT bin accuracy (most common bin) | BeT offset error (bins alone) |"
        ),
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in result["rows"]:
        bet = r.get("bet")
        bins = f"{bet['bin_accuracy']:.2f} ({bet['majority_bin_share']:.2f})" if bet else "-"
        offsets = f"{bet['offset_error']:.3f} ({bet['bins_only_error']:.3f})" if bet else "-"
        lines.append(
            f"| {r['label']} | {r['steps']:,} | {r['heldout_error']:.3f} | {r['successes']} / {r['trials']} "
            f"| {r['timing']['seconds_per_step']:.3f} | {bins} | {offsets} |"
        )
    baselines = {}
    for r in result["rows"]:
        baselines.setdefault(r["head"], r["mean_action_error"])
    lines += [
        "",
        "The mean action scores "
        + ", ".join(f"{v:.3f} held-out error on the {k} windows" for k, v in baselines.items())
        + ".",
        "",
    ]
    return "\n".join(lines)
