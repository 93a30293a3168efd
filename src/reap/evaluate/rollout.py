"""Rolling a policy through MushroomPick: one loop for data generation and evaluation."""

from __future__ import annotations

import time
from typing import Callable

import numpy as np

from reap.envs.mushroom_pick import EnvConfig, MushroomPickEnv
from reap.seeding import episode_rng

# A controller maps (observation, privileged state) to an action (8-D in chapter 4).
Controller = Callable[[dict, dict], np.ndarray]

# What run_episode records by default: chapter 4's images (from the observation) and
# low-dimensional trace (from the privileged state).
CH4_OBS_KEYS = ("gray", "depth")
CH4_STATE_KEYS = ("ee_pos", "ee_yaw", "finger_force", "mushroom_pos")


def _ch4_outcome(env) -> dict:
    return {"detached": not env.rooted, "peak_stress": float(env.peak_stress)}


def run_episode(env, controller: Controller, rng: np.random.Generator, record_images: bool = True, *,
                reset_options: dict | None = None, obs_keys: tuple[str, ...] = CH4_OBS_KEYS,
                state_keys: tuple[str, ...] = CH4_STATE_KEYS,
                outcome: Callable[[object], dict] = _ch4_outcome) -> dict:
    """Roll one episode; return per-step observations, actions, the trace and the outcome.

    Observation t is paired with the action taken at t (the robomimic convention).
    `obs_keys` are recorded from the observation (kept in their dtype; skipped when
    `record_images` is false), `state_keys` from the privileged state (as float32);
    `reset_options` are passed to env.reset beside the generator, and `outcome(env)`
    adds the environment's own end-of-episode facts.  The defaults are chapter 4's.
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


def episode_trace(episode: dict, control_hz: int) -> dict:
    """The quantities of Fig 4.5 over time: x, z, yaw and finger force."""
    obs = episode["obs"]
    return {
        "t": np.arange(len(obs["ee_yaw"])) / float(control_hz),
        "x": obs["ee_pos"][:, 0],
        "z": obs["ee_pos"][:, 2],
        "yaw": np.unwrap(obs["ee_yaw"]),
        "finger_force": obs["finger_force"],
    }


def make_env(randomisation: str, max_steps: int, render_images: bool = True) -> MushroomPickEnv:
    return MushroomPickEnv(EnvConfig(randomisation=randomisation, max_steps=max_steps), render_images=render_images)


def shared_episode_rngs(base_seed: int, count: int) -> list[np.random.Generator]:
    """The evaluation episodes every variant is rolled on (paired comparison)."""
    return [episode_rng(base_seed, index) for index in range(count)]
