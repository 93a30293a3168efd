"""Chapter 7b's demonstrations: the expert's picks with the tracked target pixel on every frame."""

import json

import numpy as np
import pytest

from reap.ch7b.data import GOAL_KEYS, check_ch7b_shard, generate_ch7b_shard, read_ch7b_shards
from reap.core.hdf5 import DatasetError


@pytest.fixture(scope="module")
def shard(tmp_path_factory):
    path = tmp_path_factory.mktemp("ch7b") / "shard.hdf5"
    summary = generate_ch7b_shard(2, 11, str(path), offsets_per_demo=1)
    return path, summary


def test_a_shard_holds_the_tracked_and_the_true_target_pixel_of_every_frame(shard):
    path, summary = shard
    check_ch7b_shard(str(path))
    assert summary["successes"] == 2 and summary["trajectories"] == 2
    trajectories = read_ch7b_shards([str(path)])
    for trajectory in trajectories:
        obs, steps = trajectory["obs"], len(trajectory["actions"])
        assert obs["rgb"].shape == (steps, 56, 84, 3)
        assert obs["target_px"].shape == obs["target_px_true"].shape == (steps, 2)
        assert obs["tracking"].shape == (steps,)
        drift = np.linalg.norm(obs["target_px"] - obs["target_px_true"], axis=1)
        assert drift.mean() < 6.0  # the tracker follows the cap, with the drift the thesis describes
        assert drift.max() > 0.5  # it is the tracked pixel, not the true one copied
        moved = np.linalg.norm(obs["target_px_true"][-1] - obs["target_px_true"][0])
        assert moved > 5.0  # the cap moves in the image as the gripper approaches it
        layout = json.loads(trajectory["attrs"]["layout"])
        assert len(layout["neighbours"]) == 2 and layout["target"]["mockup_id"] == trajectory["attrs"]["mockup_id"]


def test_the_same_seed_gives_the_same_shard(shard, tmp_path):
    path, _ = shard
    again = tmp_path / "again.hdf5"
    generate_ch7b_shard(2, 11, str(again), offsets_per_demo=1)
    for a, b in zip(read_ch7b_shards([str(path)]), read_ch7b_shards([str(again)])):
        for key in ("rgb",) + GOAL_KEYS:
            np.testing.assert_array_equal(a["obs"][key], b["obs"][key])
        np.testing.assert_array_equal(a["actions"], b["actions"])


def test_a_shard_without_the_target_pixel_is_refused_naming_it(shard, tmp_path):
    import shutil

    import h5py

    path, _ = shard
    broken = tmp_path / "no_pixel.hdf5"
    shutil.copy(path, broken)
    with h5py.File(broken, "a") as handle:
        del handle["data/demo_0/obs/target_px"]
    with pytest.raises(DatasetError, match="no_pixel.hdf5.*obs/target_px"):
        check_ch7b_shard(str(broken))
