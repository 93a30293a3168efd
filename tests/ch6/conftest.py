"""Chapter 6's shared fixtures: one gantry scene per module and the expert's manipulation."""

import numpy as np
import pytest

from reap.ch6.env import GantryPickEnv
from reap.ch6.expert import ManipulationScript, record_expert_demo


@pytest.fixture(scope="module")
def env():
    environment = GantryPickEnv()
    yield environment
    environment.close()


@pytest.fixture(scope="module")
def segment(env):
    """The manipulation cut from a real expert demonstration."""
    segment = record_expert_demo(4, n_mushrooms=3, env=env)["segment"]
    scripted, _ = ManipulationScript().actions(15)
    np.testing.assert_array_equal(segment.actions, scripted)
    return segment
