"""Chapter-6 training: spec resolution, split and windows, determinism, detector training, tuning keys."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from reap.ch6.data import generate_spiral_shard, write_detection_dataset
from reap.ch6.dataset import split_segments, windows
from reap.ch6.spec import resolve_train_spec
from reap.ch6.train import train_ch6_variant
from reap.ch6.train_detector import train_ch6_detector
from reap.ch6.tune import apply_ch6_params, check_space

pytestmark = pytest.mark.usefixtures("one_torch_thread")
TINY = {"model": {"decoder": {"hidden": [16]}, "vq": {"codebook_size": 16}}, "train": {"epochs": 2, "batch_size": 8}}


@pytest.fixture(scope="module")
def shard(tmp_path_factory):
    path = tmp_path_factory.mktemp("ch6") / "spirals.hdf5"
    generate_spiral_shard(path, seed=0, indices=[0, 1], n_pairs=16)
    return path


def test_spec_resolution_writes_the_loss_weights_into_the_model():
    r = resolve_train_spec("vq-rec", {"loss": {"beta": 0.4, "lambda_rec": 0.3}}, seed=5)
    assert r["model"]["vq"]["beta"] == 0.4 and r["model"]["lambda_rec"] == 0.3 and r["model"]["seed"] == 5
    assert resolve_train_spec("vq-norec", {}, 0)["loss"]["lambda_rec"] == 0.0
    assert resolve_train_spec("cnn-c2f", {}, 0)["loss"]["beta"] == 0.0
    with pytest.raises(ValueError, match="lambda_rec"):
        resolve_train_spec("vq-norec", {"loss": {"lambda_rec": 1.0}}, 0)
    with pytest.raises(ValueError, match="unknown"):
        resolve_train_spec("vq-rec", {"train": {"epoch": 3}}, 0)
    with pytest.raises(ValueError, match="not trained"):
        resolve_train_spec("yolo-vs", {}, 0)


def test_windows_stay_inside_their_segment_and_pad_with_its_first_frame():
    segment = np.array([0, 0, 0, 1, 1, 1, 1])
    np.testing.assert_array_equal(windows(segment, np.array([1, 3, 6]), 3), [[0, 0, 1], [3, 3, 3], [4, 5, 6]])
    np.testing.assert_array_equal(
        windows(segment, np.array([1, 3, 6]), 3, reverse=True), [[2, 2, 1], [5, 4, 3], [6, 6, 6]]
    )


def test_split_holds_out_whole_spirals_or_the_top_of_a_single_one():
    data = {"spiral": np.repeat(np.arange(6), 4)}
    seg, val = split_segments(data, 0.34, np.random.default_rng(0))
    assert val.sum() == 2 and np.array_equal(seg, data["spiral"])
    seg, val = split_segments({"spiral": np.zeros(10, int)}, 0.2, np.random.default_rng(0))
    assert list(val) == [False, True] and list(seg) == [0] * 8 + [1] * 2


def test_training_is_deterministic_and_learns(shard, tmp_path):
    a = train_ch6_variant("vq-rec", TINY, [shard], 3, tmp_path / "a", track=False)
    b = train_ch6_variant("vq-rec", TINY, [shard], 3, tmp_path / "b", track=False)
    c = train_ch6_variant("vq-rec", TINY, [shard], 4, tmp_path / "c", track=False)
    strip = lambda m: [{k: v for k, v in row.items()} for row in m["epochs"]]  # noqa: E731
    assert strip(a) == strip(b)
    sa, sb = (torch.load(m["model_path"], weights_only=True)["state_dict"] for m in (a, b))
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    assert strip(a) != strip(c)
    assert a["epochs"][-1]["train_tp"] < a["epochs"][0]["train_tp"]
    saved = json.loads((tmp_path / "a" / "train_metrics.json").read_text())
    assert saved["variant"] == "vq-rec" and len(saved["epochs"]) == 2 and "ir" in "".join(saved["epochs"][0])
    assert saved["data"]["n_val_windows"] > 0 and saved["data"]["split"] == "by spiral"


def test_training_is_tracked(shard, tmp_path, mlflow_uri):
    from mlflow.tracking import MlflowClient

    m = train_ch6_variant("cnn-c2f", {"train": {"epochs": 1, "batch_size": 8}}, [shard], 0, tmp_path)
    run = MlflowClient(tracking_uri=mlflow_uri).get_run(m["run_id"])
    assert run.data.tags["chapter"] == "ch6" and run.data.tags["variant"] == "cnn-c2f"
    assert "val_tp_error_mm" in run.data.metrics


def test_detector_trains_and_reports_held_out_ap(tmp_path):
    write_detection_dataset(tmp_path / "det.hdf5", seed=2, n_images=12)
    spec = {"train": {"epochs": 3, "batch_size": 4, "val_fraction": 0.25}}
    a = train_ch6_detector(spec, tmp_path / "det.hdf5", 0, tmp_path / "a", track=False)
    b = train_ch6_detector(spec, tmp_path / "det.hdf5", 0, tmp_path / "b", track=False)
    assert a["data"]["n_val_images"] == 3 and a["epochs"] == b["epochs"]
    assert 0.0 <= a["val"]["ap50"] <= 1.0
    assert a["epochs"][-1]["train_total"] < a["epochs"][0]["train_total"]


def test_tuning_keys():
    space = {
        "train.lr": {"type": "float", "low": 1e-4, "high": 1e-2, "log": True},
        "loss.beta": {"type": "float", "low": 0.1, "high": 1.0},
        "batch_size": {"type": "int", "low": 8, "high": 64},
    }
    assert set(check_space("vq-norec", space)) == {"train.lr", "loss.beta", "train.batch_size"}
    with pytest.raises(ValueError, match="vq-rec only"):
        check_space("vq-norec", {"loss.lambda_rec": {"type": "float", "low": 0.1, "high": 2}})
    with pytest.raises(ValueError, match="no quantiser"):
        check_space("cnn-c2f", {"loss.beta": {"type": "float", "low": 0.1, "high": 2}})
    spec = apply_ch6_params({"train": {"epochs": 3}}, {"train.lr": 0.002, "loss.lambda_rec": 0.5})
    assert spec == {"train": {"epochs": 3, "lr": 0.002}, "loss": {"lambda_rec": 0.5}}
    assert resolve_train_spec("vq-rec", spec, 0)["model"]["lambda_rec"] == 0.5


def test_tune_study_writes_tuned_yaml_that_training_accepts(shard, tmp_path, mlflow_uri):
    import yaml

    from reap.ch6.tune import tune_ch6_variant

    space = {
        "train.lr": {"type": "float", "low": 1e-4, "high": 1e-2, "log": True},
        "loss.lambda_rec": {"type": "float", "low": 0.1, "high": 2.0},
    }
    tuned = tune_ch6_variant(
        variant="vq-rec",
        spec=TINY,
        space=space,
        tune_cfg={"n_trials": 1, "seed": 0, "results_dir": str(tmp_path)},
        data_paths=[shard],
        out_yaml=str(tmp_path / "tuned.yaml"),
        summary_dir=str(tmp_path / "summary"),
    )
    saved = yaml.safe_load((tmp_path / "tuned.yaml").read_text())
    assert saved["objective"] == "val_tp_error_mm" and set(saved["params"]) == set(space)
    assert tuned["best_value"] > 0
    resolved = resolve_train_spec("vq-rec", apply_ch6_params(TINY, saved["params"]), 0)
    assert resolved["model"]["lambda_rec"] == pytest.approx(saved["params"]["loss.lambda_rec"])
