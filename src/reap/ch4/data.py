"""Generating chapter-4 datasets: scripted-expert demonstrations and OU random trajectories."""

from __future__ import annotations

import dataclasses
import json
import logging

from tqdm import tqdm

from reap.ch4.expert import ScriptedExpert
from reap.ch4.ornstein_uhlenbeck import OrnsteinUhlenbeckPolicy
from reap.ch4.rollout import make_env, run_episode
from reap.core.hdf5 import write_shard
from reap.core.seeding import episode_rng, seed_everything

log = logging.getLogger(__name__)


def generate_shard(kind: str, randomisation: str, episodes: int, seed: int, max_steps: int, out: str) -> dict:
    """Roll `episodes` episodes of `kind` ("expert" | "random") and write one shard.

    Episode i of a shard uses the generator episode_rng(seed, i); shards get distinct
    seeds from the workflow, so no two shards (and no evaluation episode) coincide.
    """
    if kind not in ("expert", "random"):
        raise ValueError(f"kind must be 'expert' or 'random', got {kind!r}")
    seed_everything(seed)
    env = make_env(randomisation, max_steps)
    records, successes = [], 0
    for index in tqdm(range(episodes), desc=f"{kind}/{randomisation} seed {seed}", unit="episode"):
        rng = episode_rng(seed, index)
        if kind == "expert":
            expert = ScriptedExpert(
                max_linear_speed=env.config.max_linear_speed, grasp_force=env.config.finger_force_limit
            )
            controller = lambda _obs, state, e=expert: e.act(state)  # noqa: E731
        else:
            policy = OrnsteinUhlenbeckPolicy(
                rng=episode_rng(seed + 1_000_003, index),
                dt=1.0 / env.config.control_hz,
                max_linear_speed=env.config.max_linear_speed,
                max_angular_speed=env.config.max_angular_speed,
                force_limit=env.config.finger_force_limit,
            )
            policy.reset()
            controller = lambda _obs, _state, p=policy: p.act()  # noqa: E731
        episode = run_episode(env, controller, rng)
        episode["episode_seed"] = [seed, index]
        successes += episode["success"]
        records.append(episode)
    env_args = {"env_name": "MushroomPick", "type": "reap", "env_kwargs": _jsonable(dataclasses.asdict(env.config))}
    write_shard(out, records, env_args, kind)
    env.close()
    summary = {
        "kind": kind,
        "randomisation": randomisation,
        "episodes": episodes,
        "seed": seed,
        "successes": successes,
        "samples": int(sum(r["steps"] for r in records)),
    }
    log.info("wrote %s: %s", out, json.dumps(summary))
    return summary


def _jsonable(value):
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return value
