"""Chapter 7a's data stage: scripted experts, raw robomimic files, states to observations."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from reap.ch7a.download import check_raw_dataset
from reap.ch7a.env import RENDER_QUALITY, env_args, fast_render_xml, flat_state, make_env, reset_to, seed_reset
from reap.ch7a.generate import generate_raw, record_episode
from reap.ch7a.observations import LOW_DIM_KEYS, split_masks, states_to_obs
from reap.ch7a.tasks import TASKS
from reap.core.hdf5 import DatasetError

SIZE = 32


@pytest.fixture(scope="module")
def lift_raw(tmp_path_factory):
    path = tmp_path_factory.mktemp("ch7a") / "lift_raw.hdf5"
    summary = generate_raw("lift", 2, seed=11, out=path)
    assert summary["demos"] == 2
    return path


@pytest.fixture(scope="module")
def lift_obs(lift_raw, tmp_path_factory):
    path = tmp_path_factory.mktemp("ch7a") / "lift_obs.hdf5"
    states_to_obs(lift_raw, path, image_size=SIZE, valid_fraction=0.5, seed=0)
    return path


@pytest.mark.parametrize("task", sorted(TASKS))
def test_the_scripted_expert_succeeds_from_a_seeded_start(task):
    env = make_env(env_args(TASKS[task].env_name))
    episode = record_episode(env, task, episode_seed=3, horizon=TASKS[task].horizon)
    env.close()
    assert episode["success"], f"{task}: the scripted expert failed in {len(episode['actions'])} steps"
    assert episode["actions"].shape[1] == 7 and np.all(np.abs(episode["actions"]) <= 1.0)


def test_one_seed_fixes_one_episode():
    env = make_env(env_args("Lift"))
    first = flat_state(env) if seed_reset(env, 5) is not None else None
    other = flat_state(env) if seed_reset(env, 6) is not None else None
    again = flat_state(env) if seed_reset(env, 5) is not None else None
    env.close()
    np.testing.assert_array_equal(first, again)
    assert not np.allclose(first, other)


def test_the_raw_file_has_robomimics_layout_and_is_reproducible(lift_raw, tmp_path):
    assert check_raw_dataset(lift_raw) == 2
    with h5py.File(lift_raw) as f:
        data = f["data"]
        args = json.loads(data.attrs["env_args"])
        assert args["env_name"] == "Lift" and args["type"] == 1
        assert data.attrs["source"] == "generated" and data.attrs["expert_successes"] == 2
        assert data.attrs["total"] == sum(data[d].attrs["num_samples"] for d in ("demo_0", "demo_1"))
        assert [n.decode() for n in f["mask/successful"][()]] == ["demo_0", "demo_1"]
        g = data["demo_0"]
        assert g["states"].shape[0] == g["actions"].shape[0] == g["dones"].shape[0]
        assert g["dones"][-1] == 1 and "<mujoco" in g.attrs["model_file"]
        states = g["states"][()]
    again = tmp_path / "again.hdf5"
    generate_raw("lift", 1, seed=11, out=again)  # demo_0's episode seed does not depend on the demo count
    with h5py.File(again) as f:
        np.testing.assert_array_equal(f["data/demo_0/states"][()], states)


def test_a_recorded_state_replays_exactly(lift_raw):
    with h5py.File(lift_raw) as f:
        g = f["data/demo_1"]
        states, xml = g["states"][()], g.attrs["model_file"]
        env = make_env(json.loads(f["data"].attrs["env_args"]))
    reset_to(env, xml, states[0])
    for t in (0, len(states) // 2, len(states) - 1):
        reset_to(env, None, states[t])
        np.testing.assert_allclose(flat_state(env), states[t])
    env.close()


def test_observations_have_both_cameras_upright_and_the_split(lift_raw, lift_obs):
    with h5py.File(lift_raw) as raw, h5py.File(lift_obs) as f:
        for i in range(2):
            obs = f[f"data/demo_{i}/obs"]
            n = raw[f"data/demo_{i}/actions"].shape[0]
            for cam in ("agentview_image", "robot0_eye_in_hand_image"):
                assert obs[cam].shape == (n, SIZE, SIZE, 3) and obs[cam].dtype == np.uint8
                assert obs[cam][()].std() > 5  # a rendered scene, not a blank buffer
            for key in LOW_DIM_KEYS:
                assert obs[key].shape[0] == n
            np.testing.assert_array_equal(f[f"data/demo_{i}/actions"][()], raw[f"data/demo_{i}/actions"][()])
        # Upright (OpenCV convention): in agentview the table, brighter than the background, fills the bottom.
        agent = f["data/demo_0/obs/agentview_image"][0].astype(float).mean(axis=(1, 2))
        assert agent[-SIZE // 4 :].mean() > agent[: SIZE // 4].mean()
        train = {n.decode() for n in f["mask/train"][()]}
        valid = {n.decode() for n in f["mask/valid"][()]}
        assert train | valid == {"demo_0", "demo_1"} and not train & valid and valid


def test_robomimics_own_sequence_dataset_reads_the_observations(lift_obs):
    import robomimic.utils.obs_utils as ObsUtils
    from robomimic.utils.dataset import SequenceDataset

    rgb = ["agentview_image", "robot0_eye_in_hand_image"]
    low_dim = ["robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos"]
    ObsUtils.initialize_obs_utils_with_obs_specs({"obs": {"rgb": rgb, "low_dim": low_dim}})
    dataset = SequenceDataset(
        hdf5_path=str(lift_obs),
        obs_keys=rgb + low_dim,
        dataset_keys=["actions"],
        frame_stack=2,
        seq_length=1,
        pad_frame_stack=True,
        hdf5_cache_mode=None,
        filter_by_attribute="train",
        load_next_obs=False,
    )
    item = dataset[0]
    assert item["obs"]["agentview_image"].shape == (2, SIZE, SIZE, 3)  # stored HWC uint8, two frames
    assert item["actions"].shape == (2, 7)  # robomimic 0.3 returns the action of every stacked frame
    processed = ObsUtils.process_obs(item["obs"]["agentview_image"], obs_key="agentview_image")
    assert processed.shape == (2, 3, SIZE, SIZE) and 0.0 <= processed.min() and processed.max() <= 1.0


def test_a_corrupt_raw_file_is_named(tmp_path):
    bad = tmp_path / "raw.hdf5"
    bad.write_bytes(b"not hdf5" * 64)
    with pytest.raises(DatasetError, match="raw.hdf5"):
        states_to_obs(bad, tmp_path / "obs.hdf5", image_size=SIZE)
    assert not (tmp_path / "obs.hdf5").exists()


def test_fast_rendering_turns_off_multisampling_and_shadows():
    xml = '<mujoco model="m"><visual><map znear="0.001"/></visual><worldbody/></mujoco>'
    once = fast_render_xml(xml)
    assert 'shadowsize="0"' in once and 'offsamples="0"' in once and 'znear="0.001"' in once
    assert fast_render_xml(once) == once
    assert all(f'{k}="{v}"' in fast_render_xml('<mujoco model="m"/>') for k, v in RENDER_QUALITY.items())


def test_the_split_is_seeded_disjoint_and_complete():
    names = [f"demo_{i}" for i in range(20)]
    a, b = split_masks(names, 0.1, 3), split_masks(names, 0.1, 3)
    assert a == b and len(a["valid"]) == 2 and sorted(a["train"] + a["valid"], key=names.index) == names
    assert split_masks(["demo_0"], 0.5, 0) == {"train": ["demo_0"], "valid": []}
