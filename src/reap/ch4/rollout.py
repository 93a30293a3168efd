"""Chapter 4's episodes: what a MushroomPick rollout records, and its Fig 4.5 trace."""

from __future__ import annotations

import numpy as np

from reap.ch4.env import EnvConfig, MushroomPickEnv
from reap.core import rollout
from reap.core.rollout import Controller

# Recorded from the observation (the images) and from the privileged state (the trace).
OBS_KEYS = ("gray", "depth")
STATE_KEYS = ("ee_pos", "ee_yaw", "finger_force", "mushroom_pos")


def _outcome(env) -> dict:
    return {"detached": not env.rooted, "peak_stress": float(env.peak_stress)}


def run_episode(env, controller: Controller, rng: np.random.Generator, record_images: bool = True, **kwargs) -> dict:
    """``reap.core.rollout.run_episode`` with chapter 4's recorded keys and outcome."""
    kwargs = {"obs_keys": OBS_KEYS, "state_keys": STATE_KEYS, "outcome": _outcome, **kwargs}
    return rollout.run_episode(env, controller, rng, record_images, **kwargs)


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
