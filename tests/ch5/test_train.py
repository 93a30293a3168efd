"""Chapter-5 training: windows per head, the split by demonstration, outputs, determinism,
tracking, pruning, and the tune stage's key mapping.  Tiny networks on two recorded
demonstrations (one trains, one validates), one torch thread."""

import json

import numpy as np
import pytest
import torch

from reap.ch5.data import generate_ch5_shard
from reap.ch5.dataset import Ch5Frames, WindowShape, make_windows
from reap.ch5.models import load_checkpoint, load_policy
from reap.ch5.spec import resolve_train_spec
from reap.ch5.train import train_ch5_variant
from reap.ch5.tune import apply_ch5_params, full_space
from reap.core.tracking import config_hash

SMALL_ENCODER = {"encoder": {"channels": [4, 2]}}
MODELS = {
    "ConvVQDense": {**SMALL_ENCODER, "head": {"hidden": [32]}},
    "ConvBeT": {**SMALL_ENCODER, "head": {"n_bins": 4, "window": 2, "n_layer": 1, "n_head": 2, "n_embd": 16}},
    "ConvDP": {
        **SMALL_ENCODER,
        "head": {
            "down_dims": [16, 32],
            "obs_feature_dim": 16,
            "step_embed_dim": 16,
            "num_train_timesteps": 8,
            "n_groups": 4,
        },
    },
}
TRAIN = {"epochs": 2, "batch_size": 128, "val_fraction": 0.5, "val_action_windows": 32}


def spec(variant):
    return {"model": MODELS[variant], "train": TRAIN}


# Tiny models fight over two cores when torch uses both; one thread keeps them fast.
pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def shard(tmp_path_factory):
    path = tmp_path_factory.mktemp("ch5data") / "demos.hdf5"
    generate_ch5_shard([1, 2], 2, 3, str(path))
    return str(path)


@pytest.fixture(scope="module")
def dense_run(shard, mlflow_uri, tmp_path_factory):
    return train_ch5_variant("ConvVQDense", spec("ConvVQDense"), [shard], 5, tmp_path_factory.mktemp("dense"))


def _deterministic(metrics):
    return {
        k: v for k, v in metrics.items() if k not in ("timing", "model_path", "metrics_path", "run_id", "provenance")
    }


def test_windows_follow_each_head():
    data = Ch5Frames(
        np.zeros((7, 3, 2, 2), np.uint8),
        np.zeros((7, 5), np.float32),
        np.ones(7, int),
        np.array([0, 0, 0, 0, 0, 1, 1]),
        np.array([0, 5]),
        np.array([5, 2]),
        np.array([0, 1]),
    )
    both = np.array([True, True])
    obs, act = make_windows(data, both, WindowShape(1, 1))  # Dense: every step, its own action
    assert obs.ravel().tolist() == act.ravel().tolist() == list(range(7))
    obs, act = make_windows(data, both, WindowShape(3, 3))  # BeT: inside the trajectory only
    assert obs.tolist() == act.tolist() == [[0, 1, 2], [1, 2, 3], [2, 3, 4]]
    # DP: 2 frames, 4 actions, one step padded before, one after (edge values repeated)
    obs, act = make_windows(data, np.array([True, False]), WindowShape(2, 4, 1, 1))
    assert obs.tolist() == [[0, 0], [0, 1], [1, 2], [2, 3]]
    assert act.tolist() == [[0, 0, 1, 2], [0, 1, 2, 3], [1, 2, 3, 4], [2, 3, 4, 4]]


def test_dense_outputs_split_and_checkpoint(dense_run, shard):
    written = json.loads(open(dense_run["metrics_path"]).read())
    assert [r["epoch"] for r in written["epochs"]] == [1, 2]
    assert written["val_loss"] == written["epochs"][-1]["val_loss"]
    assert written["best_val_action_mse"] == min(r["val_action_mse"] for r in written["epochs"])
    data = written["data"]
    assert data["n_demonstrations"] == 2 and len(data["val_demonstrations"]) == 1
    assert data["val_demonstrations"][0][0] == shard
    assert data["n_train_windows"] + data["n_val_windows"] == data["n_steps"]  # Dense: one window per step
    assert set(data["train_steps_per_mockup"]) <= {"1", "2"}
    assert written["tags"]["encoder_pretrained"] == "n/a"
    assert written["timing"]["samples_per_s"] > 0
    ckpt = load_checkpoint(dense_run["model_path"])
    assert ckpt["meta"]["spec"] == resolve_train_spec("ConvVQDense", spec("ConvVQDense"), 5)
    # two epochs of ceil(windows / batch) optimiser steps: what Table 5.1 says each row was given
    steps_per_epoch = -(-data["n_train_windows"] // ckpt["meta"]["spec"]["train"]["batch_size"])
    assert (ckpt["meta"]["epochs"], ckpt["meta"]["optimiser_steps"]) == (2, 2 * steps_per_epoch)
    assert ckpt["spec"]["seed"] == 5 and ckpt["spec"]["encoder"]["channels"] == [4, 2]
    np.testing.assert_allclose(ckpt["state_dict"]["action_mean"].numpy(), written["action_mean"], rtol=1e-6)
    policy = load_policy(dense_run["model_path"])
    a = policy.act(np.zeros((56, 84, 3), np.uint8), proprio=np.array([0.28, 0.0, 1.0, 1.0], np.float32))
    assert a.shape == (1, 5) and np.all(np.isfinite(a))
    assert written["checkpoint"]["kind"] == "best"
    assert written["checkpoint"]["val_action_mse"] == written["best_val_action_mse"]
    np.testing.assert_allclose(ckpt["state_dict"]["proprio_std"].numpy() > 0, True)


def test_same_seed_is_bit_identical(dense_run, shard, tmp_path):
    again = train_ch5_variant("ConvVQDense", spec("ConvVQDense"), [shard], 5, tmp_path, track=False)
    assert _deterministic(again) == _deterministic(dense_run)
    sa = load_checkpoint(dense_run["model_path"])["state_dict"]
    sb = load_checkpoint(again["model_path"])["state_dict"]
    assert sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)


@pytest.mark.parametrize("variant", ["ConvBeT", "ConvDP"])
def test_bet_and_dp_train_and_write_outputs(variant, shard, tmp_path):
    out = train_ch5_variant(variant, spec(variant), [shard], 0, tmp_path, track=False)
    assert (tmp_path / "model.pt").is_file() and (tmp_path / "train_metrics.json").is_file()
    window = out["data"]["window"]
    if variant == "ConvBeT":
        assert (window["obs_horizon"], window["action_horizon"]) == (2, 2)
        assert bool(load_checkpoint(out["model_path"])["state_dict"]["head.bins_fitted"])
    else:
        assert window == {"obs_horizon": 2, "action_horizon": 16, "pad_before": 1, "pad_after": 7}
    assert all(np.isfinite(r["val_loss"]) and np.isfinite(r["val_action_mse"]) for r in out["epochs"])
    policy = load_policy(out["model_path"])
    proprio = np.tile(np.array([0.28, 0.0, 1.0, 1.0], np.float32), (2, 1))
    assert policy.act(np.zeros((2, 56, 84, 3), np.uint8), proprio=proprio).shape == (policy.exec_horizon, 5)


def test_training_is_one_tracked_run(dense_run, mlflow_uri):
    from mlflow.tracking import MlflowClient

    c = MlflowClient(tracking_uri=mlflow_uri)
    r = c.get_run(dense_run["run_id"])
    t = r.data.tags
    assert r.info.status == "FINISHED"
    assert (t["chapter"], t["variant"], t["seed"], t["job"]) == ("ch5", "ConvVQDense", "5", "train")
    assert t["config_hash"] == config_hash(resolve_train_spec("ConvVQDense", spec("ConvVQDense"), 5))
    assert t["encoder_pretrained"] == "n/a" and t["ch5_bottleneck"] == "vq"
    assert r.data.params["model.bottleneck.type"] == "vq" and r.data.params["train.epochs"] == "2"
    hist = sorted(c.get_metric_history(dense_run["run_id"], "val_loss"), key=lambda m: m.step)
    assert [(m.step, m.value) for m in hist if m.step > 0] == [(e["epoch"], e["val_loss"]) for e in dense_run["epochs"]]
    assert sorted(a.path for a in c.list_artifacts(dense_run["run_id"])) == [
        "model.pt",
        "spec.json",
        "train_metrics.json",
    ]


def test_callback_can_stop_training(shard, tmp_path, mlflow_uri):
    from optuna import TrialPruned

    seen = []

    def prune(epoch, row):
        seen.append((epoch, sorted(k for k in row if k.startswith("val_"))[:2]))
        raise TrialPruned()

    with pytest.raises(TrialPruned):
        train_ch5_variant(
            "ConvVQDense", spec("ConvVQDense"), [shard], 1, tmp_path, callback=prune, job="tune", run_name="pruned"
        )
    assert seen == [(1, ["val_action_mse", "val_bc_mse"])] and not (tmp_path / "model.pt").exists()
    from mlflow.tracking import MlflowClient

    c = MlflowClient(tracking_uri=mlflow_uri)
    runs = c.search_runs([c.get_experiment_by_name("reap-ch5").experiment_id], "tags.job = 'tune'")
    assert [r.info.status for r in runs] == ["KILLED"]


def test_spec_is_checked():
    with pytest.raises(ValueError, match="unknown keys in spec.train"):
        resolve_train_spec("ConvDense", {"train": {"epoch": 3}}, 0)
    with pytest.raises(ValueError, match="unknown top-level"):
        resolve_train_spec("ConvDense", {"head": {}}, 0)
    with pytest.raises(ValueError, match="unknown head"):
        resolve_train_spec("ConvDense", {"model": {"head": {"n_bins": 3}}}, 0)


def test_tuned_keys_reach_the_model_or_the_training():
    space = {
        "head.n_bins": {"type": "int", "low": 4, "high": 8},
        "lr": {"type": "float", "low": 1e-4, "high": 1e-3},
        "model.bottleneck.beta": {"type": "float", "low": 0.1, "high": 1.0},
    }
    assert sorted(full_space(space)) == ["model.bottleneck.beta", "model.head.n_bins", "train.lr"]
    out = apply_ch5_params(
        {"model": {"head": {"window": 2}}, "train": {"epochs": 1}},
        {"head.n_bins": 6, "train.lr": 1e-4, "model.bottleneck.beta": 0.5},
    )
    assert out == {
        "model": {"head": {"window": 2, "n_bins": 6}, "bottleneck": {"beta": 0.5}},
        "train": {"epochs": 1, "lr": 1e-4},
    }
