"""Rolling a controller through an environment: one loop for data generation and evaluation."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from reap.core.seeding import episode_rng

# A controller maps (observation, privileged state) to an action.
Controller = Callable[[dict, dict], np.ndarray]


def _no_outcome(env) -> dict:
    return {}


def run_episode(
    env,
    controller: Controller,
    rng: np.random.Generator,
    record_images: bool = True,
    *,
    reset_options: dict | None = None,
    obs_keys: tuple[str, ...],
    state_keys: tuple[str, ...],
    outcome: Callable[[object], dict] = _no_outcome,
) -> dict:
    """Roll one episode; return per-step observations, actions, the trace and the outcome.

    Observation t is paired with the action taken at t (the robomimic convention).
    `obs_keys` are recorded from the observation (kept in their dtype; skipped when
    `record_images` is false), `state_keys` from the privileged state (as float32);
    `reset_options` are passed to env.reset beside the generator, and `outcome(env)`
    adds the environment's own end-of-episode facts.
    """
    obs, info = env.reset(options={**(reset_options or {}), "rng": rng})
    images = {key: [] for key in obs_keys}
    lowdim = {key: [] for key in state_keys}
    actions, rewards, dones, act_seconds = [], [], [], []
    state, success = info["state"], False
    while True:
        if record_images:
            for key in obs_keys:
                images[key].append(obs[key])
        for key in lowdim:
            lowdim[key].append(state[key])
        started = time.perf_counter()
        action = np.asarray(controller(obs, state), np.float32)
        act_seconds.append(time.perf_counter() - started)
        obs, reward, terminated, truncated, info = env.step(action)
        state, success = info["state"], info["success"]
        actions.append(action)
        rewards.append(reward)
        dones.append(terminated or truncated)
        if terminated or truncated:
            break
    episode_obs = {k: np.asarray(v, np.float32) for k, v in lowdim.items()}
    if record_images:
        episode_obs.update({k: np.asarray(v) for k, v in images.items()})
    return {
        "obs": episode_obs,
        "actions": np.asarray(actions, np.float32),
        "rewards": np.asarray(rewards, np.float32),
        "dones": np.asarray(dones, np.uint8),
        "success": bool(success),
        "steps": len(actions),
        "act_seconds": np.asarray(act_seconds),
        "final_state": state,
        **outcome(env),
    }


def shared_episode_rngs(base_seed: int, count: int, first: int = 0) -> list[np.random.Generator]:
    """The evaluation episodes every variant is rolled on (paired comparison): episodes
    ``first`` .. ``first + count - 1`` (a round of them, reap.core.rounds)."""
    return [episode_rng(base_seed, index) for index in range(int(first), int(first) + int(count))]
