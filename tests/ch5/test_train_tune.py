"""The chapter-5 tune stage on a real (tiny) study: BeT's bins searched on the
held-out action error, tuned.yaml written with full spec keys and read back by training."""

import pytest
import yaml

from reap.ch5.data import generate_ch5_shard
from reap.ch5.spec import resolve_train_spec
from reap.ch5.tune import apply_ch5_params, tune_ch5_variant

BET = {"encoder": {"channels": [4, 2]}, "head": {"window": 2, "n_layer": 1, "n_head": 2, "n_embd": 16}}
TRAIN = {"epochs": 1, "batch_size": 128, "val_fraction": 0.5, "val_action_windows": 32}


# Tiny models fight over two cores when torch uses both; one thread keeps them fast.
pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def shard(tmp_path_factory):
    path = tmp_path_factory.mktemp("ch5data") / "demos.hdf5"
    generate_ch5_shard([3, 4], 2, 8, str(path))
    return str(path)


def test_tuning_bet_bins_writes_tuned_yaml(shard, tmp_path, mlflow_uri):
    tiny = {"model": BET, "train": TRAIN}
    tuned = tune_ch5_variant(
        variant="ConvBeT",
        spec=tiny,
        space={"head.n_bins": {"type": "int", "low": 2, "high": 6}},
        tune_cfg={"n_trials": 2, "seed": 0, "pruner": "none", "storage": f"sqlite:///{tmp_path / 'optuna.db'}"},
        data_paths=[shard],
        out_yaml=str(tmp_path / "tuned.yaml"),
        summary_dir=str(tmp_path / "s"),
    )
    assert tuned["objective"] == "val_action_mse" and set(tuned["params"]) == {"model.head.n_bins"}
    assert yaml.safe_load((tmp_path / "tuned.yaml").read_text())["params"] == tuned["params"]
    assert (tmp_path / "s" / "summary.json").is_file() and (tmp_path / "s" / "history.png").is_file()
    trained = resolve_train_spec("ConvBeT", apply_ch5_params(tiny, tuned["params"]), 0)
    assert trained["model"]["head"]["n_bins"] == tuned["params"]["model.head.n_bins"]


def test_rollout_objective_needs_a_validation_seed(shard, tmp_path):
    with pytest.raises(ValueError, match="rollout_eval_seed"):
        tune_ch5_variant(
            variant="ConvBeT",
            spec={"model": BET, "train": TRAIN},
            space={},
            tune_cfg={"n_trials": 1, "seed": 0, "objective": "rollout"},
            data_paths=[shard],
            out_yaml=str(tmp_path / "t.yaml"),
            summary_dir=str(tmp_path / "s"),
        )
