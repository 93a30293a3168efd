"""Shards in the robomimic layout: round trip, atomic writes, corrupt files named."""

import json

import h5py
import numpy as np
import pytest

from reap.ch4.data import generate_shard
from reap.core.hdf5 import DatasetError, check_shard, load_images_actions, read_episodes, write_shard


def _episode(steps: int, value: int) -> dict:
    return {
        "obs": {
            "gray": np.full((steps, 61, 89, 1), value, np.uint8),
            "depth": np.full((steps, 61, 89, 1), 255 - value, np.uint8),
            "ee_pos": np.zeros((steps, 3), np.float32),
        },
        "actions": np.full((steps, 8), value / 100, np.float32),
        "rewards": np.zeros(steps, np.float32),
        "dones": np.eye(1, steps, steps - 1, dtype=np.uint8)[0],
        "success": True,
        "episode_seed": [1, value],
    }


def test_round_trip_keeps_the_robomimic_layout(tmp_path):
    path = tmp_path / "shard.hdf5"
    write_shard(path, [_episode(5, 10), _episode(3, 20)], {"env_name": "MushroomPick"}, "expert")
    with h5py.File(path) as handle:
        assert handle["data"].attrs["total"] == 8
        assert json.loads(handle["data"].attrs["env_args"])["env_name"] == "MushroomPick"
        assert handle["data/demo_1/obs/gray"].shape == (3, 61, 89, 1)  # (T, H, W, C), as robomimic
        assert handle["data/demo_0/actions"].shape == (5, 8)
        assert set(handle["data/demo_0"]) == {"obs", "actions", "rewards", "dones"}
    loaded = load_images_actions([str(path)], "gray")
    assert loaded["images"].shape == (8, 1, 61, 89)
    assert loaded["images"][0, 0, 0, 0] == pytest.approx(10 / 255)
    np.testing.assert_array_equal(loaded["episode"], [0] * 5 + [1] * 3)
    depth = load_images_actions([str(path)], "depth")
    assert depth["images"][-1, 0, 0, 0] == pytest.approx(235 / 255)
    assert read_episodes(path)[1]["episode_seed"] == [1, 20]
    assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary file left


def test_failed_demonstrations_are_marked_and_left_out_of_training(tmp_path):
    path = tmp_path / "shard.hdf5"
    failed = {**_episode(4, 30), "success": False}
    write_shard(path, [_episode(5, 10), failed, _episode(3, 20)], {}, "expert")
    with h5py.File(path) as handle:  # robomimic's filter keys
        assert [n.decode() for n in handle["mask/successful"][()]] == ["demo_0", "demo_2"]
        assert [n.decode() for n in handle["mask/failed"][()]] == ["demo_1"]
    assert [e["episode_seed"] for e in read_episodes(path, filter_key="successful")] == [[1, 10], [1, 20]]
    assert len(read_episodes(path)) == 3
    loaded = load_images_actions([str(path)], "gray", filter_key="successful")
    assert loaded["excluded"] == 1 and loaded["images"].shape[0] == 8
    with pytest.raises(DatasetError, match="mask/nonsense"):
        read_episodes(path, filter_key="nonsense")
    with h5py.File(path, "a") as handle:  # a shard written before masks: the success attribute decides
        del handle["mask"]
    assert len(read_episodes(path, filter_key="successful")) == 2


def test_chapter4_training_reads_only_successful_demonstrations(tmp_path):
    from reap.ch4.train import train_variant

    path = tmp_path / "expert.hdf5"
    episodes = [_episode(6, 10 + i) for i in range(4)] + [{**_episode(6, 90), "success": False}]
    write_shard(path, episodes, {}, "expert")
    spec = {
        "observation": "gray",
        "pretrain_random": False,
        "train": {
            "epochs": {"random_vae": 0, "expert_vae": 1, "joint": 1},
            "batch_size": 8,
            "val_fraction": 0.25,
            "latent_dim": 4,
            "hidden": [8],
            "channels": [4, 4, 4],
        },
    }
    out = train_variant("expert_only-partial-gray", spec, [], [str(path)], 0, tmp_path / "run", track=False)
    assert out["data"]["n_failed_expert_episodes_excluded"] == 1
    assert out["data"]["n_train_frames"] + out["data"]["n_val_frames"] == 24


def test_a_corrupt_file_is_named(tmp_path):
    path = tmp_path / "broken.hdf5"
    path.write_bytes(b"this is not hdf5")
    with pytest.raises(DatasetError, match="broken.hdf5"):
        check_shard(path)
    with pytest.raises(DatasetError, match="broken.hdf5"):
        load_images_actions([str(path)], "gray")


def test_an_inconsistent_file_is_named(tmp_path):
    path = tmp_path / "short.hdf5"
    write_shard(path, [_episode(4, 1)], {}, "expert")
    with h5py.File(path, "a") as handle:
        del handle["data/demo_0/obs/depth"]
        handle["data/demo_0/obs/depth"] = np.zeros((2, 61, 89, 1), np.uint8)
    with pytest.raises(DatasetError, match="short.hdf5.*obs/depth has 2 rows"):
        check_shard(path)


def test_images_without_a_channel_axis_are_refused_naming_the_file(tmp_path):
    path = tmp_path / "old.hdf5"
    write_shard(path, [_episode(4, 1)], {}, "expert")
    with h5py.File(path, "a") as handle:
        del handle["data/demo_0/obs/gray"]
        handle["data/demo_0/obs/gray"] = np.zeros((4, 61, 89), np.uint8)  # the layout before (T, H, W, C)
    with pytest.raises(DatasetError, match=r"old.hdf5.*obs/gray has shape \(4, 61, 89\), expected \(T, H, W, C\)"):
        load_images_actions([str(path)], "gray")


def test_missing_file_is_named(tmp_path):
    with pytest.raises(DatasetError, match="nowhere.hdf5: file does not exist"):
        check_shard(tmp_path / "nowhere.hdf5")


def test_generated_shards_are_reproducible_and_complete(tmp_path):
    first, second = tmp_path / "a.hdf5", tmp_path / "b.hdf5"
    summary = generate_shard("expert", "full", 2, seed=7, max_steps=150, out=str(first))
    generate_shard("expert", "full", 2, seed=7, max_steps=150, out=str(second))
    check_shard(first)
    assert summary["successes"] == 2
    a, b = read_episodes(first), read_episodes(second)
    for ea, eb in zip(a, b):
        np.testing.assert_array_equal(ea["obs"]["gray"], eb["obs"]["gray"])
        np.testing.assert_array_equal(ea["actions"], eb["actions"])
    random = tmp_path / "r.hdf5"
    generate_shard("random", "partial", 1, seed=8, max_steps=40, out=str(random))
    episode = read_episodes(random)[0]
    assert episode["actions"].shape == (40, 8)
    assert episode["actions"][:, :6].std(axis=0).min() > 0  # every velocity channel moves


def test_a_corrupt_compressed_chunk_names_the_file(tmp_path):
    # The file's structure is intact, so the shard check passes; the damage shows only when
    # the chunk is decompressed, and must then name the file, not surface as a bare OSError.
    path = tmp_path / "shard.hdf5"
    rng = np.random.default_rng(0)
    episode = _episode(6, 10)
    episode["obs"]["gray"] = rng.integers(0, 256, (6, 61, 89, 1), dtype=np.uint8)  # incompressible: a long chunk
    write_shard(path, [episode], {"env_name": "MushroomPick"}, "expert")
    with h5py.File(path) as handle:
        chunk = handle["data/demo_0/obs/gray"].id.get_chunk_info(0)
    with open(path, "r+b") as fh:
        fh.seek(chunk.byte_offset + chunk.size // 2)
        fh.write(b"\xff" * 64)
    check_shard(path)
    with pytest.raises(DatasetError, match=r"shard.hdf5.*demo_0"):
        read_episodes(path)
