"""Same config and seed, same numbers: data, training and evaluation on the CPU."""

import json

import numpy as np
import pytest
import torch

from reap.ch4.data import generate_shard
from reap.ch4.evaluate import evaluate_policy
from reap.ch4.train import train_variant

SPEC = {
    "observation": "gray",
    "pretrain_random": True,
    "randomisation": "partial",
    "train": {
        "batch_size": 32,
        "latent_dim": 8,
        "hidden": [32, 32],
        "channels": [8, 8, 8, 8],
        "epochs": {"random_vae": 1, "expert_vae": 1, "joint": 2},
        "threads": 1,
    },
}


@pytest.fixture(scope="module")
def shards(tmp_path_factory):
    root = tmp_path_factory.mktemp("data")
    expert, random = root / "expert.hdf5", root / "random.hdf5"
    generate_shard("expert", "partial", 3, seed=21, max_steps=150, out=str(expert))
    generate_shard("random", "partial", 1, seed=22, max_steps=60, out=str(random))
    return str(expert), str(random)


def _pipeline(shards, out_dir, seed):
    expert, random = shards
    metrics = train_variant("det", SPEC, [random], [expert], seed, out_dir)
    result = evaluate_policy(
        variant="det",
        model_path=metrics["model_path"],
        randomisation="partial",
        episodes=2,
        episode_seed=99,
        max_steps=60,
        out=str(out_dir / "eval.json"),
        trace=str(out_dir / "trace.npz"),
        seed=seed,
    )
    return metrics, result, dict(np.load(out_dir / "trace.npz"))


def test_same_seed_gives_identical_metrics_weights_and_rollouts(shards, tmp_path, monkeypatch):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    first = _pipeline(shards, tmp_path / "a", seed=5)
    second = _pipeline(shards, tmp_path / "b", seed=5)
    strip = lambda m: {
        k: v for k, v in m.items() if k not in ("timing", "model_path", "metrics_path", "run_id", "provenance")
    }  # noqa: E731
    assert json.dumps(strip(first[0]), sort_keys=True) == json.dumps(strip(second[0]), sort_keys=True)
    weights_a = torch.load(tmp_path / "a" / "model.pt", weights_only=True)["state_dict"]
    weights_b = torch.load(tmp_path / "b" / "model.pt", weights_only=True)["state_dict"]
    assert all(torch.equal(weights_a[k], weights_b[k]) for k in weights_a)
    for key in ("successes", "steps", "success_rate"):
        assert first[1][key] == second[1][key]
    for key in first[2]:
        np.testing.assert_array_equal(first[2][key], second[2][key])
    other = train_variant("det", SPEC, [shards[1]], [shards[0]], 6, tmp_path / "c")
    assert other["stages"]["joint"]["epochs"] != first[0]["stages"]["joint"]["epochs"]


def test_rounds_of_episodes_merge_into_what_one_evaluation_writes(shards, tmp_path, monkeypatch):
    # reap.core.rounds: an episode is a pure function of (episode seed, index), so two rounds
    # of two episodes, merged, hold what one evaluation of four does, key by key (timings,
    # provenance and the round bookkeeping aside)
    from reap.ch4.records import ROUND_MERGE

    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    metrics = train_variant("det", SPEC, [shards[1]], [shards[0]], 5, tmp_path / "m")
    common = {"variant": "det", "model_path": metrics["model_path"], "randomisation": "partial",
              "episode_seed": 99, "max_steps": 60, "seed": 5}  # fmt: skip
    whole = evaluate_policy(**common, episodes=4, out=str(tmp_path / "whole.json"), trace=str(tmp_path / "w.npz"))
    parts = [
        evaluate_policy(
            **common,
            episodes=2,
            first_episode=2 * r,
            round_index=r,
            out=str(tmp_path / f"r{r}.json"),
            trace=str(tmp_path / f"r{r}.npz"),
        )  # fmt: skip
        for r in (0, 1)
    ]
    merged = ROUND_MERGE.merge(parts)
    assert not (tmp_path / "r1.npz").exists()  # episode 0's trace comes from round 0 only
    aside = set(ROUND_MERGE.volatile) | {"rounds", "round", "first_scene"}
    assert {k for k in merged if k not in aside} == {k for k in whole if k not in aside}
    for key in merged:
        if key not in aside:
            assert merged[key] == whole[key], key
