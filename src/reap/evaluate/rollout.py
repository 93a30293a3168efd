"""Rolling a policy through MushroomPick: one loop for data generation and evaluation."""

from __future__ import annotations

import time
from typing import Callable

import numpy as np

from reap.envs.mushroom_pick import EnvConfig, MushroomPickEnv
from reap.seeding import episode_rng

# A controller maps (observation, privileged state) to an 8-D action.
Controller = Callable[[dict, dict], np.ndarray]


def run_episode(env: MushroomPickEnv, controller: Controller, rng: np.random.Generator, record_images: bool = True) -> dict:
    """Roll one episode; return per-step observations, actions, the trace and the outcome.

    Observation t is paired with the action taken at t (the robomimic convention).
    """
    obs, info = env.reset(options={"rng": rng})
    images = {"gray": [], "depth": []}
    lowdim = {"ee_pos": [], "ee_yaw": [], "finger_force": [], "mushroom_pos": []}
    actions, rewards, dones, act_seconds = [], [], [], []
    state, success = info["state"], False
    while True:
        if record_images:
            images["gray"].append(obs["gray"])
            images["depth"].append(obs["depth"])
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
        episode_obs.update({k: np.asarray(v, np.uint8) for k, v in images.items()})
    return {
        "obs": episode_obs,
        "actions": np.asarray(actions, np.float32),
        "rewards": np.asarray(rewards, np.float32),
        "dones": np.asarray(dones, np.uint8),
        "success": bool(success),
        "steps": len(actions),
        "act_seconds": np.asarray(act_seconds),
        "detached": not env.rooted,
        "peak_stress": float(env.peak_stress),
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
