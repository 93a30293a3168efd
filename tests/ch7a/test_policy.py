"""Chapter 7a's pipelines on a rendered observation file: windows, one training step, actions."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from reap.ch7a.dataset import Demonstrations, WindowBatches, load_demonstrations
from reap.ch7a.models.policy import CAMERA_KEYS, Ch7aPolicy
from reap.core.nn.windows import window_indices

from .specs import PIPELINES, SIZE, TRAIN


@pytest.fixture(scope="module")
def demos(obs_file):
    return load_demonstrations(obs_file, "train")


def test_windows_pad_at_both_ends_and_stay_inside_their_demo():
    demos = Demonstrations({}, np.zeros((7, 9)), np.zeros((7, 7)), np.array([0, 3]), np.array([3, 7]), ["a", "b"])
    obs, act = window_indices(demos, obs_horizon=2, action_horizon=3)
    assert obs.tolist()[:3] == [[0, 0], [0, 1], [1, 2]] and obs.tolist()[3] == [3, 3]
    assert act.tolist()[2] == [1, 2, 2] and act.tolist()[-1] == [5, 6, 6]


@pytest.mark.parametrize("name", sorted(PIPELINES))
def test_a_pipeline_trains_a_step_and_acts_within_the_action_range(demos, name):
    torch.manual_seed(0)
    policy = Ch7aPolicy(PIPELINES[name], image_size=SIZE)
    policy.seed_mesh(0)
    policy.fit_statistics(demos.actions, demos.proprio)
    batches = WindowBatches(demos, policy.obs_horizon, policy.action_horizon)
    assert len(batches) == len(demos.actions)
    batch = batches.batch(np.arange(8))
    assert batch["images"][CAMERA_KEYS[0]].shape == (8, 2, 3, SIZE, SIZE)
    optimiser = torch.optim.Adam(policy.parameters(), 1e-3)
    loss, _ = policy.loss(batch)
    optimiser.zero_grad()
    loss.backward()
    for cam in CAMERA_KEYS:
        assert any(p.grad is not None and torch.any(p.grad != 0) for p in policy.encoders[cam].parameters())
    optimiser.step()
    policy.eval()
    frames = {cam: demos.images[cam][:2] for cam in CAMERA_KEYS}
    actions = policy.act(frames, demos.proprio[:2], torch.Generator().manual_seed(0))
    assert actions.shape == (policy.exec_horizon, 7) and np.all(np.abs(actions) <= 1.0)


def test_training_writes_a_checkpoint_that_reloads_and_repeats_with_its_seed(obs_file, demos, tmp_path):
    from reap.ch7a.train import load_policy, train_ch7a_pipeline

    obs = obs_file
    spec = {"model": PIPELINES["ModifiedDP"], "train": TRAIN}
    first = train_ch7a_pipeline("lift", "ModifiedDP", spec, obs, 0, tmp_path / "a", track=False)
    again = train_ch7a_pipeline("lift", "ModifiedDP", spec, obs, 0, tmp_path / "b", track=False)
    assert first["epochs"] == again["epochs"] and "val_loss" in first["epochs"][0]
    policy, meta = load_policy(tmp_path / "a" / "model.pt")
    assert meta["pipeline"] == "ModifiedDP" and meta["provenance"]["inputs"]
    frames = {cam: demos.images[cam][:2] for cam in CAMERA_KEYS}
    a = policy.act(frames, demos.proprio[:2], torch.Generator().manual_seed(0))
    b = load_policy(tmp_path / "b" / "model.pt")[0].act(frames, demos.proprio[:2], torch.Generator().manual_seed(0))
    np.testing.assert_array_equal(a, b)


def test_every_configured_pipeline_builds_at_the_default_image_size():
    import yaml

    from reap.ch7a.config import pipeline_model

    from conftest import PROFILES

    config = yaml.safe_load(PROFILES["default"].read_text())
    size = config["ch7a"]["data"]["image_size"]
    images = {cam: torch.zeros(1, 2, 3, size, size) for cam in CAMERA_KEYS}
    for name, entry in config["ch7a"]["pipelines"].items():
        policy = Ch7aPolicy(pipeline_model(entry), image_size=size).eval()
        policy.seed_mesh(0)
        with torch.no_grad():
            emb = policy.embed(images, torch.zeros(1, 2, 9))
        assert emb.shape[:2] == (1, 2) and policy.obs_horizon == 2, name
