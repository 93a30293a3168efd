"""Chapter 7b end to end on a tiny scale: demonstrations -> training -> rollouts with the tracker online."""

import json

import numpy as np
import pytest
import torch

from reap.ch7b.data import generate_ch7b_shard
from reap.ch7b.evaluate import evaluate_ch7b, evaluation_scenes, scenes_digest
from reap.ch7b.scene import GoalSceneConfig
from reap.ch7b.train import load_policy, train_ch7b_pipeline
from reap.sims.xarm.pick import XArmPickConfig

HEAD = {"type": "diffusion", "obs_horizon": 2, "pred_horizon": 8, "action_steps": 4, "down_dims": [16, 32]}
TRAIN = {"epochs": 1, "batch_size": 16, "lr": 1e-3, "weight_decay": 1e-6, "grad_clip": 1.0, "threads": 1}
TRAIN |= {"valid_fraction": 0.5, "val_action_windows": 4}
PIPELINES = {
    "ModifiedDP-coords": {
        "encoder": {"type": "repl", "slots": 3, "layers": 1, "resnet_norm": "group"},
        "goal": {"mode": "coords"},
        "head": {**HEAD, "num_inference_steps": 4},
    },
    "DP-without-frames": {
        "encoder": {"type": "resnet18", "norm": "group"},
        "frames": "blank",
        "goal": {"mode": "drawn"},
        "head": {**HEAD, "num_inference_steps": 4},
    },
}


@pytest.fixture(scope="module")
def shard(tmp_path_factory):
    path = tmp_path_factory.mktemp("ch7b_data") / "shard.hdf5"
    generate_ch7b_shard(2, 5, str(path), offsets_per_demo=1)
    return path


@pytest.fixture(scope="module")
def trained(shard, tmp_path_factory):
    out = {}
    for name, model in PIPELINES.items():
        run = tmp_path_factory.mktemp(name)
        out[name] = train_ch7b_pipeline(name, {"model": model, "train": TRAIN}, [shard], 0, run, track=False)
    return out


def test_training_is_seeded_and_writes_a_loadable_policy(shard, trained, tmp_path):
    first = trained["ModifiedDP-coords"]
    again = train_ch7b_pipeline(
        "ModifiedDP-coords",
        {"model": PIPELINES["ModifiedDP-coords"], "train": TRAIN},
        [shard],
        0,
        tmp_path,
        track=False,
    )
    assert first["epochs"] == again["epochs"] and np.isfinite(first["val_action_mse"])
    assert first["data"]["train_demonstrations"] == first["data"]["valid_demonstrations"] == 1
    a, _ = load_policy(first["model_path"])
    b, _ = load_policy(again["model_path"])
    for (name, x), y in zip(a.state_dict().items(), b.state_dict().values()):
        assert torch.equal(x, y), name


def test_rollouts_share_their_scenes_and_name_each_outcome(trained, tmp_path):
    evals = {}
    for name, result in trained.items():
        evals[name] = evaluate_ch7b(
            result["model_path"], tmp_path / f"{name}.json", tmp_path / f"{name}.npz",
            trials=2, episode_seed=77, max_seconds=2.0, track=False,
        )  # fmt: skip
    a, b = evals.values()
    assert a["scenes_sha256"] == b["scenes_sha256"]  # every pipeline meets the same scenes
    for summary in evals.values():
        assert len(summary["outcomes"]) == 2 and set(summary["outcomes"]) <= {"picked", "wrong mushroom", "missed"}
        assert summary["success_rate"] + summary["wrong_mushroom_rate"] + summary["missed_rate"] == pytest.approx(1)
        for trial in summary["trial_results"]:
            assert trial["seconds"] <= 2.0 + 1e-6 and trial["policy_steps"] >= 1
    written = json.loads((tmp_path / "DP-without-frames.json").read_text())
    assert written["outcomes"] == b["outcomes"]
    trace = np.load(tmp_path / "DP-without-frames.npz")
    assert trace["tracked_px"].shape == trace["true_px"].shape and trace["tracked_px"].shape[1] == 2
    again = evaluate_ch7b(
        trained["DP-without-frames"]["model_path"], tmp_path / "again.json", tmp_path / "again.npz",
        trials=2, episode_seed=77, max_seconds=2.0, track=False,
    )  # fmt: skip
    assert again["trial_results"] == b["trial_results"]  # the same seed gives the same rollouts


def test_the_scenes_depend_on_the_episode_seed_only():
    config, scene = XArmPickConfig(), GoalSceneConfig()
    assert scenes_digest(evaluation_scenes(config, scene, 3, 4)) == scenes_digest(
        evaluation_scenes(config, scene, 3, 4)
    )
    assert scenes_digest(evaluation_scenes(config, scene, 3, 4)) != scenes_digest(
        evaluation_scenes(config, scene, 4, 4)
    )
