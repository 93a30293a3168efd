"""Robomimic-format demonstrations recorded from the scripted experts (the offline source).

The layout is robomimic's raw one, the same as its downloadable ``demo_v141.hdf5``::

    data/                     attrs: env_args (JSON), env, total, source = "generated",
                                     data_source (JSON: kind, task, seed, demos, attempts)
      demo_N/                 attrs: model_file (MuJoCo XML), num_samples, episode_seed
        states (T, S)         MuJoCo's flattened state before each action
        actions (T, 7)        OSC_POSE delta action, gripper
        rewards (T,)  dones (T,)
    mask/successful           robomimic's filter key: every stored demo succeeded

Only successful episodes are kept, as in robomimic's curated datasets; the attempts and
failures are counted in ``data.attrs`` so the success rate of the expert is on record.
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
from tqdm import tqdm

from reap.ch7a.env import env_args, flat_state, make_env, seed_reset
from reap.ch7a.experts import make_expert
from reap.ch7a.raw import terminal_dones
from reap.ch7a.source import DATA_SOURCE_ATTR, generated_record
from reap.ch7a.tasks import task as get_task
from reap.core.io import atomic_write
from reap.core.seeding import derived_seed

RAW_SOURCE_ATTR = "source"


def record_episode(env, task: str, episode_seed: int, horizon: int) -> dict:
    """One scripted episode from a seeded reset; states, actions, rewards and success."""
    seed_reset(env, episode_seed)
    expert = make_expert(task, env, np.random.default_rng(derived_seed(episode_seed, 0xE7)))
    states, actions, rewards = [], [], []
    success, settle = False, 0
    for _ in range(horizon):
        states.append(flat_state(env))
        action = expert.act(env)
        _, reward, _, _ = env.step(action)
        actions.append(action)
        rewards.append(float(reward))
        if env._check_success():
            success = True
            settle += 1
            if expert.done or settle >= 10:  # a few steps of holding the success, as human demos end
                break
        else:
            settle = 0
    return {
        "states": np.asarray(states),
        "actions": np.asarray(actions, dtype=np.float64),
        "rewards": np.asarray(rewards, dtype=np.float64),
        "success": success,
        "model_file": env.sim.model.get_xml(),
    }


def generate_raw(task: str, n_demos: int, seed: int, out: str | Path, max_attempts_factor: int = 3) -> dict:
    """Record ``n_demos`` successful scripted demonstrations of ``task`` into ``out``.

    Episode seeds derive from ``seed`` and the attempt number, so a shard is reproducible
    and two shards with different seeds never share an episode.
    """
    spec = get_task(task)
    args = env_args(spec.env_name)
    env = make_env(args)
    demos, attempts = [], 0
    with tqdm(total=n_demos, desc=f"ch7a {task} demos", unit="demo") as bar:
        while len(demos) < n_demos:
            if attempts >= max_attempts_factor * max(n_demos, 1):
                raise RuntimeError(
                    f"ch7a {task}: the scripted expert succeeded {len(demos)} times in {attempts} attempts; "
                    f"{n_demos} were asked for"
                )
            episode_seed = derived_seed(seed, attempts)
            attempts += 1
            episode = record_episode(env, task, episode_seed, spec.horizon)
            if episode["success"]:
                demos.append((episode_seed, episode))
                bar.update(1)
    env.close()

    def write(tmp: Path) -> None:
        with h5py.File(tmp, "w") as f:
            data = f.create_group("data")
            for i, (episode_seed, ep) in enumerate(demos):
                g = data.create_group(f"demo_{i}")
                g.create_dataset("states", data=ep["states"])
                g.create_dataset("actions", data=ep["actions"])
                g.create_dataset("rewards", data=ep["rewards"])
                g.create_dataset("dones", data=terminal_dones(len(ep["actions"])))
                g.attrs["model_file"] = ep["model_file"]
                g.attrs["num_samples"] = len(ep["actions"])
                g.attrs["episode_seed"] = int(episode_seed)
            data.attrs["env_args"] = json.dumps(args)
            data.attrs["env"] = spec.env_name
            data.attrs["total"] = int(sum(len(ep["actions"]) for _, ep in demos))
            data.attrs[RAW_SOURCE_ATTR] = "generated"
            data.attrs["expert_attempts"] = attempts
            data.attrs["expert_successes"] = len(demos)
            data.attrs[DATA_SOURCE_ATTR] = json.dumps(
                generated_record(task, seed, len(demos), attempts), sort_keys=True
            )
            f.create_group("mask").create_dataset(
                "successful", data=np.array([f"demo_{i}" for i in range(len(demos))], dtype="S")
            )

    atomic_write(Path(out), write)
    lengths = [len(ep["actions"]) for _, ep in demos]
    return {
        "task": task,
        "demos": len(demos),
        "attempts": attempts,
        "mean_length": float(np.mean(lengths)),
        "data_source": generated_record(task, seed, len(demos), attempts),
    }
