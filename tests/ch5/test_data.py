"""Chapter-5 demonstrations: sub-sampling to 3 Hz, shard determinism, the held-out mock-up."""

import h5py
import numpy as np
import pytest

from reap.ch5.data import check_ch5_shard, generate_ch5_shard, read_ch5_shards, record_demonstration
from reap.ch5.rollout import rollout_ch5
from reap.core.hdf5 import DatasetError
from reap.core.seeding import episode_rng
from reap.sims.xarm.mockups import HELD_OUT_MOCKUP, TRAIN_MOCKUPS
from reap.sims.xarm.pick import XArmPickConfig, XArmPickEnv, hold_physics_steps
from reap.sims.xarm.recording import RECORD_HZ_CHOICES, subsample, subsample_actions


def _synthetic_episode(steps: int, record_hz: int) -> dict:
    rng = np.random.default_rng(steps)
    return {
        "obs": {
            "rgb": np.arange(steps, dtype=np.int64)[:, None, None, None] * np.ones((1, 56, 84, 3), np.int64),
            "ee_pos": rng.normal(size=(steps, 3)).astype(np.float32),
            "ee_yaw": np.zeros((steps, 1), np.float32),
            "grip": np.ones((steps, 1), np.float32),
        },
        "actions": rng.uniform(-0.05, 0.05, size=(steps, 5)).astype(np.float32),
        "success": True,
        "mockup_id": 2,
        "record_hz": float(record_hz),
        "sim_hz": 240,
        "seconds": steps / record_hz,
        "episode_seed": [1, 0],
        "source_episode": 0,
    }


@pytest.mark.parametrize("record_hz", RECORD_HZ_CHOICES)
def test_subsampling_gives_k_interleaved_trajectories(record_hz):
    steps, k = 601, record_hz // 3
    episode = _synthetic_episode(steps, record_hz)
    trajectories = subsample(episode)
    assert len(trajectories) == k and 10 <= k <= 13
    used = []
    for offset, trajectory in enumerate(trajectories):
        n = (steps - offset) // k
        frames = trajectory["obs"]["rgb"][:, 0, 0, 0]
        np.testing.assert_array_equal(frames, offset + k * np.arange(n))
        assert trajectory["actions"].shape == (n, 5) and trajectory["obs"]["mockup_id"].shape == (n,)
        assert trajectory["attrs"]["offset"] == offset and trajectory["attrs"]["stride"] == k
        assert trajectory["dones"][-1] == 1 and trajectory["dones"].sum() == 1
        used.extend(frames.tolist())
    assert sorted(used) == list(range(len(used)))  # every frame once, only the short tail dropped
    assert steps - len(used) < k


def test_subsampled_action_is_the_duration_weighted_mean():
    actions = np.array([[0.01, 0, 0, 0, 0], [0.03, 0, 0, 0.3, 1], [0.05, 0, 0, 0.6, 1]], np.float32)
    mean = subsample_actions(actions, np.array([1, 1, 2]))
    np.testing.assert_allclose(mean, [0.035, 0, 0, 0.375, 0.75], atol=1e-7)
    durations = [hold_physics_steps(i, 240, 33) for i in range(11)]
    assert sum(durations) == 80 and set(durations) == {7, 8}


@pytest.fixture(scope="module")
def recorded():
    env = XArmPickEnv(XArmPickConfig(), render_images=False)
    episodes = {
        hz: record_demonstration(env, 1 + i, episode_rng(9, i), hz, render=False) for i, hz in enumerate((30, 39))
    }
    yield env, episodes
    env.close()


def test_a_demonstration_splits_into_10_to_13_trajectories(recorded):
    _, episodes = recorded
    for hz, episode in episodes.items():
        k = hz // 3
        assert episode["success"] and 17.0 <= episode["seconds"] <= 20.5
        trajectories = subsample(episode)
        assert len(trajectories) == k
        assert [len(t["actions"]) for t in trajectories] == [(episode["steps"] - o) // k for o in range(k)]
        assert sum(len(t["actions"]) for t in trajectories) > episode["steps"] - k


def test_subsampled_actions_held_at_3Hz_replay_the_demonstration(recorded):
    """The first sub-sampled trajectory, rolled out at 3 Hz, retraces the recorded pose and picks."""
    env, episodes = recorded
    episode = episodes[30]
    first = subsample(episode)[0]
    actions = iter(first["actions"])
    targets = []

    def replay(_obs):
        targets.append(env.target_pos.copy())
        return next(actions, first["actions"][-1])  # hold the last (lifting) action past the end

    result = rollout_ch5(replay, episode["mockup_id"], episode_rng(9, 0), env=env)
    recorded_targets = episode["obs"]["target_pos"][::10]
    np.testing.assert_allclose(np.array(targets[: len(recorded_targets)]), recorded_targets, atol=1e-6)
    assert result["success"]


@pytest.fixture(scope="module")
def shards(tmp_path_factory):
    root = tmp_path_factory.mktemp("ch5")
    a, b = str(root / "a.hdf5"), str(root / "b.hdf5")
    summary = generate_ch5_shard([1, 4], 2, seed=3, out=a)
    generate_ch5_shard([1, 4], 2, seed=3, out=b)
    return a, b, summary


def test_generated_shards_are_deterministic_and_complete(shards):
    a, b, summary = shards
    check_ch5_shard(a)
    assert summary["successes"] == 2 and summary["failed"] == 0
    first, second = read_ch5_shards([a]), read_ch5_shards([b])
    assert len(first) == summary["trajectories"] == sum(r // 3 for r in summary["record_hz"])
    for ta, tb in zip(first, second):
        for key in ta["obs"]:
            np.testing.assert_array_equal(ta["obs"][key], tb["obs"][key])
        np.testing.assert_array_equal(ta["actions"], tb["actions"])
    t = first[0]
    assert t["obs"]["rgb"].shape[1:] == (56, 84, 3) and t["obs"]["rgb"].dtype == np.uint8
    assert t["obs"]["ee_pos"].shape[1:] == (3,) and t["obs"]["ee_yaw"].shape[1:] == (1,)
    assert t["obs"]["grip"].shape[1:] == (1,) and t["actions"].shape[1:] == (5,)
    assert t["obs"]["rgb"].std() > 5
    with h5py.File(a) as handle:
        assert handle["data"].attrs["control_hz"] == 3.0 and handle["data"].attrs["recorded_episodes"] == 2
        assert handle["data"].attrs["total"] == summary["samples"]


def test_the_held_out_mockup_is_never_in_training_shards(shards, tmp_path):
    a, _, _ = shards
    for trajectory in read_ch5_shards([a]):
        assert set(np.unique(trajectory["obs"]["mockup_id"])) <= set(TRAIN_MOCKUPS)
        assert trajectory["attrs"]["mockup_id"] != HELD_OUT_MOCKUP
    with pytest.raises(ValueError, match="held out"):
        generate_ch5_shard([1, HELD_OUT_MOCKUP], 1, seed=0, out=str(tmp_path / "x.hdf5"))
    assert not list(tmp_path.iterdir())


def test_a_chapter_4_shape_is_refused(shards, tmp_path):
    a, _, _ = shards
    path = tmp_path / "bad.hdf5"
    path.write_bytes(open(a, "rb").read())
    with h5py.File(path, "a") as handle:
        del handle["data/demo_0/obs/mockup_id"]
    with pytest.raises(DatasetError, match="bad.hdf5.*obs/mockup_id"):
        check_ch5_shard(path)
