"""The simulated tasks are registered with Gymnasium under reap/ ids."""

import gymnasium
import numpy as np
import pytest

import reap
from reap.ch4.env import MushroomPickEnv
from reap.ch6.env import GantryPickEnv
from reap.sims.xarm.pick import XArmPickEnv


@pytest.mark.parametrize(
    ("env_id", "cls"),
    [
        ("reap/MushroomPick-v0", MushroomPickEnv),
        ("reap/XArmPick-v0", XArmPickEnv),
        ("reap/GantryPick-v0", GantryPickEnv),
    ],
)
def test_registered_env_is_the_chapter_env_and_steps(env_id, cls):
    assert env_id in reap.GYM_ENVS
    env = gymnasium.make(env_id)
    try:
        assert isinstance(env.unwrapped, cls)
        obs, _ = env.reset(seed=0)
        assert env.observation_space.contains(obs)
        obs, reward, terminated, truncated, _ = env.step(np.zeros(env.action_space.shape, np.float32))
        assert env.observation_space.contains(obs) and not terminated
    finally:
        env.close()
