"""Shared chapter-7a fixtures: one small rendered Lift observation file for the pipeline tests."""

import pytest

from reap.ch7a.generate import generate_raw
from reap.ch7a.observations import states_to_obs

from .specs import SIZE


@pytest.fixture(scope="session")
def obs_file(tmp_path_factory):
    """Two scripted Lift demonstrations rendered at SIZE px, one of them held out."""
    d = tmp_path_factory.mktemp("ch7a_obs")
    generate_raw("lift", 2, seed=21, out=d / "raw.hdf5")
    states_to_obs(d / "raw.hdf5", d / "obs.hdf5", image_size=SIZE, valid_fraction=0.5, seed=0)
    return d / "obs.hdf5"
