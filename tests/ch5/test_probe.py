"""`reap ch5-probe-diffusion` and `reap ch5-probe-bet`: the low-dimensional recipe probe of the heads.

The features of the training data and of the closed loop come from one function, the
recorded demonstrations are the shards' own, the probe's output is complete and the
same twice, and BeT's bins and offsets are scored where the answer is known.  Tiny
heads, two demonstrations, a few optimiser steps, short trials.
"""

import json

import numpy as np
import pytest

from reap.ch5.data import generate_ch5_shard, read_ch5_shards
from reap.ch5.probe import (
    BET_SETTINGS,
    FEATURES,
    RECIPES,
    Normalised,
    bet_diagnostics,
    build_head,
    load_probe_config,
    lowdim_trajectories,
    planned_demonstrations,
    record_lowdim_demonstration,
    run_probe,
    state_features,
)
from reap.sims.xarm.expert import PickExpert
from reap.sims.xarm.pick import XArmPickConfig, XArmPickEnv

pytestmark = pytest.mark.usefixtures("one_torch_thread")

TINY = dict(
    demos=2,
    steps=[5, 10],
    recipes=["dense", "dp-sample", "bet"],
    trials=2,
    down_dims=[16, 32],
    obs_feature_dim=16,
    max_seconds=2.0,
    progress=False,
)
ROW_KEYS = {
    "recipe",
    "label",
    "head",
    "prediction_type",
    "steps",
    "heldout_error",
    "mean_action_error",
    "bet",
    "train_loss",
    "successes",
    "trials",
    "per_mockup",
    "trial_results",
    "n_train_windows",
    "n_heldout_windows",
    "parameters",
    "timing",
}


@pytest.fixture(scope="module")
def config(repo):
    return load_probe_config(repo / "config" / "config.yaml")


class RecordingExpert(PickExpert):
    """The expert, noting the probe's features of every state it is handed (the live env.state())."""

    def reset(self):
        super().reset()
        self.seen = []

    def act(self, state):
        self.seen.append(state_features(state))
        return super().act(state)


def test_recorded_features_are_those_of_the_live_state(config):
    demo = next(planned_demonstrations(config))
    env = XArmPickEnv(XArmPickConfig(), render_images=False)
    try:
        expert = RecordingExpert()
        episode = record_lowdim_demonstration(env, demo, expert)
        trajectories = lowdim_trajectories(episode, config["ch5"]["data"]["offsets_per_demo"])
        # The first step's features, straight from env.state() after the same reset.
        next_demo = next(planned_demonstrations(config))
        env.reset(
            options={
                "mockup_id": next_demo.mockup_id,
                "control_hz": float(next_demo.record_hz),
                "rng": next_demo.layout_rng,
            }
        )
        first = state_features(env.state())
    finally:
        env.close()
    assert episode["success"] and len(trajectories) == 3
    seen = np.stack(expert.seen)
    for trajectory in trajectories:
        k, offset = trajectory["attrs"]["stride"], trajectory["attrs"]["offset"]
        feats = trajectory["features"]
        assert feats.shape == (len(trajectory["actions"]), len(FEATURES)) and feats.dtype == np.float32
        np.testing.assert_array_equal(feats, seen[offset + k * np.arange(len(feats))])
    np.testing.assert_array_equal(trajectories[0]["features"][0], first)
    # The features mean what they say: the gripper starts open, above the cap, with |(sin, cos)| = 1.
    f = trajectories[0]["features"][0]
    assert f[6] > 0.9 and f[2] < 0 and abs(f[4] ** 2 + f[5] ** 2 - 1) < 1e-5


def test_recorded_trajectories_are_the_shards(config, tmp_path):
    """Same seeds, mock-up, rate and sub-sampling as `reap ch5-generate`: the same actions and poses."""
    data = config["ch5"]["data"]
    demo = next(planned_demonstrations(config))
    shard = tmp_path / "shard.hdf5"
    generate_ch5_shard(data["mockups"], 1, demo.seed, str(shard), offsets_per_demo=data["offsets_per_demo"])
    env = XArmPickEnv(XArmPickConfig(), render_images=False)
    try:
        ours = lowdim_trajectories(record_lowdim_demonstration(env, demo), data["offsets_per_demo"])
    finally:
        env.close()
    theirs = read_ch5_shards([str(shard)], keys=("ee_pos", "ee_yaw", "grip", "mockup_id"))
    assert len(ours) == len(theirs)
    for a, b in zip(ours, theirs):
        np.testing.assert_array_equal(a["actions"], b["actions"])
        for key in ("ee_pos", "ee_yaw", "grip"):
            np.testing.assert_array_equal(a["obs"][key].reshape(b["obs"][key].shape), b["obs"][key])


def _without_timing(value):
    if isinstance(value, dict):
        return {k: _without_timing(v) for k, v in value.items() if k != "timing"}
    if isinstance(value, list):
        return [_without_timing(v) for v in value]
    return value


def test_probe_output_is_complete_and_deterministic(repo, tmp_path):
    from reap.cli import build_parser

    first = run_probe(repo / "config" / "config.yaml", tmp_path / "a" / "probe.json", **TINY)
    argv = ["ch5-probe-diffusion", "--config", str(repo / "config" / "config.yaml"), "--out", str(tmp_path / "b.json")]
    argv += ["--demos", "2", "--steps", "5", "10", "--recipes", "dense", "dp-sample", "bet", "--trials", "2"]
    argv += ["--down-dims", "16", "32", "--obs-feature-dim", "16", "--max-seconds", "2"]
    args = build_parser().parse_args(argv)
    args.func(args)
    second = json.loads((tmp_path / "b.json").read_text())

    assert json.loads((tmp_path / "a" / "probe.json").read_text()) == json.loads(json.dumps(first))
    assert _without_timing(json.loads(json.dumps(first))) == _without_timing(second)

    rows = first["rows"]
    assert [(r["recipe"], r["steps"]) for r in rows] == [
        ("dense", 5),
        ("dense", 10),
        ("dp-sample", 5),
        ("dp-sample", 10),
        ("bet", 5),
        ("bet", 10),
    ]
    for row in rows:
        assert set(row) == ROW_KEYS
        assert (row["bet"] is None) == (row["head"] != "bet")
        assert row["label"] == RECIPES[row["recipe"]][0] and row["trials"] == 2 == len(row["trial_results"])
        assert [t["mockup_id"] for t in row["trial_results"]] == [1, 2]  # Table 5.1's first trials
        assert np.isfinite(row["heldout_error"]) and row["mean_action_error"] > 0
        assert row["timing"]["seconds_per_step"] > 0
    assert first["data"]["n_demonstrations"] == 2 and len(first["data"]["heldout_demonstrations"]) == 1
    assert first["settings"]["num_inference_steps"] == 16 and first["settings"]["eval_seed"] == 5150
    table = (tmp_path / "a" / "probe.md").read_text()
    assert "| DP, sample (x0) prediction | 10 |" in table and table.count("\n| ") == 7
    bet = rows[-1]["bet"]
    assert 0.0 <= bet["bin_accuracy"] <= 1.0 and 1 / bet["n_bins"] <= bet["majority_bin_share"] <= 1.0
    assert bet["n_bins"] == 32 and bet["offset_error"] >= 0 and bet["bins_only_error"] >= 0


def test_every_bet_recipe_says_what_it_changes_in_the_head():
    assert {name for name, (_, kind, _) in RECIPES.items() if kind == "bet"} == set(BET_SETTINGS)


def _known_bet_case(n_bins=4, per_bin=30, seed=0):
    """A BeT head with ``n_bins`` bins on windows of one step whose actions are ``n_bins``
    values, each ``per_bin`` times with a small jitter: the bins are the values, the offsets
    the jitter.  Each step's first feature is its row, so a stand-in network can answer."""
    import torch

    rng = np.random.default_rng(seed)
    values = rng.normal(size=(n_bins, 5)).astype(np.float32) * 3
    which = np.repeat(np.arange(n_bins), per_bin)
    actions = torch.from_numpy(values[which] + rng.normal(scale=0.05, size=(len(which), 5)).astype(np.float32))
    features = torch.zeros(len(which), len(FEATURES))
    features[:, 0] = torch.arange(len(which), dtype=torch.float32)
    norm = Normalised(features, actions, np.zeros(7), np.ones(7), np.zeros(5), np.ones(5), np.ones(len(which), bool))
    head = build_head("bet-bins8", down_dims=[16], obs_feature_dim=16, inference_steps=None, seed=seed)
    head.n_bins = n_bins  # the recipe's head, with as many bins as the actions have values
    head.bin_centres = torch.zeros(n_bins, 5)
    head.fit_bins(actions.numpy())
    steps = np.arange(len(which))
    return head, norm, (steps[:, None], steps[:, None]), actions


def test_bet_diagnostics_score_bins_and_offsets_where_the_answer_is_known():
    import torch

    head, norm, windows, actions = _known_bet_case()
    true_bin, true_offset = head.encode_actions(actions)
    jitter = float((true_offset**2).mean())
    assert 0 < jitter < 0.01  # the bins found the four values

    def oracle(emb):  # the recorded action's bin and its exact offset, for every bin
        rows = emb[..., 0].long()
        logits = torch.nn.functional.one_hot(true_bin[rows], head.n_bins).float() * 10
        return logits, true_offset[rows][..., None, :].expand(*rows.shape, head.n_bins, 5)

    head._logits_offsets = oracle
    scores = bet_diagnostics(head, norm, windows)
    assert scores["bin_accuracy"] == 1.0 and scores["majority_bin_share"] == pytest.approx(0.25)
    assert scores["offset_error"] == pytest.approx(0.0, abs=1e-12)
    assert scores["bins_only_error"] == pytest.approx(jitter, rel=1e-5)

    def one_bin(emb):  # always bin 0, with no offsets
        logits = torch.zeros(*emb.shape[:-1], head.n_bins)
        logits[..., 0] = 10.0
        return logits, torch.zeros(*emb.shape[:-1], head.n_bins, 5)

    head._logits_offsets = one_bin
    scores = bet_diagnostics(head, norm, windows)
    assert scores["bin_accuracy"] == pytest.approx(float(np.mean(true_bin.numpy() == 0)))
    assert scores["offset_error"] == pytest.approx(jitter, rel=1e-5)  # no offset: the jitter left
