"""Chapter-5 evaluation: the documented eval.json, the trace and embeddings files, the shared
trials, the Diffusion Policy step override, the expert's trace and the MLflow run.
Untrained tiny policies (a checkpoint is all evaluation needs), two trials each."""

import json
import os

import numpy as np
import pytest

from reap.ch5.evaluate import evaluate_ch5, evaluate_expert, expert_trace
from reap.ch5.models import build_policy, save_checkpoint, variant_spec
from reap.core.device import describe, resolve_device
from reap.core.io import file_digest

EVAL_KEYS = {
    "round",  # the round's place (reap.core.rounds): index, first trial, the chapter's plan
    "first_scene",
    "round_plan",
    "chapter",
    "variant",
    "seed",
    "model",
    "eval_seed",
    "trials",
    "max_seconds",
    "n_demonstrations",
    "control_hz",
    "num_inference_steps",
    "exec_horizon",
    "pred_horizon",
    "provenance",
    "train_provenance",
    "successes",
    "mockup_ids",
    "trial_results",
    "success_rate",
    "per_mockup",
    "inference_ms_batch1",
    "inference_ms_per_step",
    "act_ms_mean",
    "parameters",
    "training",
    "encoder_pretrained",
    "encoder_weights",
    "tags",
    "threads",
    "wall_seconds",
    "device",
}
SMALL = {
    "ConvVQDense": {"encoder": {"channels": [4, 2]}, "head": {"hidden": [16]}},
    "ConvDP": {
        "encoder": {"channels": [4, 2]},
        "head": {
            "down_dims": [16, 32],
            "obs_feature_dim": 16,
            "step_embed_dim": 16,
            "num_train_timesteps": 20,
            "n_groups": 4,
        },
    },
}


# Tiny models fight over two cores when torch uses both; one thread keeps them fast.
pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _checkpoint(variant, path):
    policy = build_policy(variant_spec(variant, SMALL[variant]))
    policy.set_action_stats(np.zeros(5), np.full(5, 0.02))
    save_checkpoint(path, policy, meta={"variant": variant, "n_demonstrations": 7})
    return str(path)


def _evaluate(variant, d, **kw):
    model = _checkpoint(variant, d / "model.pt")
    paths = {k: str(d / f"{k}.{ext}") for k, ext in (("eval", "json"), ("trace", "npz"), ("emb", "npz"))}
    result = evaluate_ch5(
        variant, model, 2, 77, paths["eval"], paths["trace"], paths["emb"], 3, max_seconds=6.0, latency_repeats=2, **kw
    )
    return result, paths


@pytest.fixture(scope="module")
def dense(tmp_path_factory, mlflow_uri):
    return _evaluate("ConvVQDense", tmp_path_factory.mktemp("dense"))


def test_eval_json_is_as_documented(dense):
    result, paths = dense
    written = json.loads(open(paths["eval"]).read())
    assert set(written) == EVAL_KEYS and written["variant"] == "ConvVQDense"
    assert written["trials"] == 2 and written["mockup_ids"] == [1, 2]  # mock-ups in turn
    assert written["n_demonstrations"] == 7  # as the checkpoint says it was trained
    assert [r["index"] for r in written["trial_results"]] == [0, 1]
    assert written["successes"] == [int(r["success"]) for r in written["trial_results"]]
    assert all(r["steps"] == 18 for r in written["trial_results"] if not r["success"])  # 6 s at 3 Hz
    per = written["per_mockup"]
    assert sorted(per) == ["1", "2", "3", "4", "5"] and per["5"]["held_out"] and per["3"]["trials"] == 0
    assert per["1"]["trials"] == 1 and per["1"]["success_rate"] == written["successes"][0]
    assert written["success_rate"] == np.mean(written["successes"])
    assert written["inference_ms_batch1"] > 0 and written["num_inference_steps"] is None
    assert written["parameters"]["total"] > 0 and written["encoder_pretrained"] == "n/a"
    # provenance: the evaluated model by sha256; this checkpoint was saved by hand, not by a
    # training run, so it carries no training record
    model = os.path.join(os.path.dirname(paths["eval"]), "model.pt")
    assert written["provenance"]["inputs"]["model"] == {model: file_digest(model)}
    assert written["provenance"]["code_hash"] and written["train_provenance"] is None
    assert written["device"] == describe(resolve_device())  # where the policy ran: "cpu" unless REAP_DEVICE says


def test_trace_and_embeddings(dense):
    _, paths = dense
    with np.load(paths["trace"]) as t:
        assert {"t", "x", "y", "z", "yaw", "close", "success", "mockup_id", "trial"} <= set(t.files)
        assert len(t["t"]) == len(t["x"]) == len(t["close"]) and int(t["mockup_id"]) == 1
    with np.load(paths["emb"]) as e:
        steps = len(e["step"])
        assert steps == 18 and e["embeddings"].dtype == np.float32
        assert e["step"].tolist() == list(range(steps)) and set(e["trial"].tolist()) == {0}
        assert e["embeddings"].shape == (steps, 10 * 14 * 21)  # codes of 10 on a 14 x 21 grid


def test_same_trials_same_outcome(dense, tmp_path):
    again, _ = _evaluate("ConvVQDense", tmp_path, track=False)
    first, _ = dense
    assert again["trial_results"] == first["trial_results"]


def test_diffusion_steps_override(tmp_path):
    result, _ = _evaluate("ConvDP", tmp_path, track=False, num_inference_steps=2)
    assert result["num_inference_steps"] == 2 and result["exec_horizon"] == 8
    assert result["inference_ms_per_step"] == pytest.approx(result["inference_ms_batch1"] / 8)


def test_eval_is_one_tracked_run(dense, mlflow_uri):
    from mlflow.tracking import MlflowClient

    c = MlflowClient(tracking_uri=mlflow_uri)
    runs = c.search_runs([c.get_experiment_by_name("reap-ch5").experiment_id], "tags.job = 'eval'")
    assert len(runs) == 1
    r = runs[0]
    assert r.data.tags["variant"] == "ConvVQDense" and r.data.tags["encoder_pretrained"] == "n/a"
    assert r.data.metrics["success_rate"] == dense[0]["success_rate"]
    assert "success_rate_mockup1" in r.data.metrics
    assert sorted(a.path for a in c.list_artifacts(r.info.run_id)) == ["emb.npz", "eval.json", "trace.npz"]


def test_expert_trace_is_the_first_trial(tmp_path):
    out = tmp_path / "expert.npz"
    r = expert_trace(77, str(out))
    assert r["mockup_id"] == 1 and r["success"]
    with np.load(out) as t:
        assert t["z"][-1] > 0.26 and t["close"].max() == 1.0


def test_expert_is_scored_on_the_shared_trials(tmp_path):
    r = evaluate_expert(5, 77, str(tmp_path / "eval.json"), str(tmp_path / "trace.npz"))
    assert r["variant"] == "Expert" and r["mockup_ids"] == [1, 2, 3, 4, 5]
    assert r["success_rate"] == 1.0 and r["per_mockup"]["5"]["held_out"] and r["device"] == "cpu"
    assert json.loads((tmp_path / "eval.json").read_text())["successes"] == [1] * 5
    expert_trace(77, str(tmp_path / "t0.npz"))
    with np.load(tmp_path / "trace.npz") as t, np.load(tmp_path / "t0.npz") as t0:
        np.testing.assert_array_equal(t["z"], t0["z"])  # trial 0 is expert_trace's
