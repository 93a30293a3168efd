"""A real chapter-4 study: trials train the model, nest under the study in MLflow, and
the best parameters land in tuned.yaml, which training then applies."""

import json

import mlflow
import yaml

from reap.ch4.data import generate_shard
from reap.ch4.tune import tune_variant
from reap.core.tune.stage import load_tuned

SPEC = {
    "approach": "expert_only",
    "observation": "gray",
    "pretrain_random": False,
    "randomisation": "partial",
    "train": {
        "batch_size": 32,
        "hidden": [16, 16],
        "channels": [4, 4, 4, 4],
        "epochs": {"random_vae": 0, "expert_vae": 1, "joint": 2},
        "threads": 1,
    },
}
SPACE = {
    "lr": {"type": "float", "low": 1e-4, "high": 1e-2, "log": True},
    "latent_dim": {"type": "int", "low": 4, "high": 8, "step": 4},
}


def test_study_writes_tuned_parameters_and_nests_its_trials(tmp_path, monkeypatch):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    shard = tmp_path / "expert.hdf5"
    generate_shard("expert", "partial", 2, seed=3, max_steps=150, out=str(shard))
    settings = {
        "n_trials": 2,
        "seed": 0,
        "pruner": "median",
        "objective": "val_loss",
        "storage": f"sqlite:///{tmp_path / 'optuna.db'}",
    }
    tuned = tune_variant(
        variant="v",
        spec=SPEC,
        space=SPACE,
        tune_cfg=settings,
        random_paths=[],
        expert_paths=[str(shard)],
        out_yaml=str(tmp_path / "tuned.yaml"),
        summary_dir=str(tmp_path / "tune"),
    )
    on_disk = yaml.safe_load((tmp_path / "tuned.yaml").read_text())
    assert on_disk == tuned and set(on_disk["params"]) == {"train.lr", "train.latent_dim"}
    assert load_tuned(str(tmp_path / "tuned.yaml")) == on_disk["params"]
    summary = json.loads((tmp_path / "tune" / "summary.json").read_text())
    assert len(summary["trials"]) == 2 and summary["best_value"] == tuned["best_value"]
    assert (tmp_path / "tune" / "history.png").stat().st_size > 0

    runs = mlflow.search_runs(experiment_names=["reap-ch4"], output_format="list")
    study = [r for r in runs if r.data.tags["job"] == "tune"]
    trials = [r for r in runs if r.data.tags["job"] == "tune-trial"]
    assert len(study) == 1 and len(trials) == 2
    assert all(r.data.tags["mlflow.parentRunId"] == study[0].info.run_id for r in trials)
    assert {float(r.data.params["train.lr"]) for r in trials} == {t["params"]["train.lr"] for t in summary["trials"]}

    # Rerunning with more trials continues the same study.
    again = tune_variant(
        variant="v",
        spec=SPEC,
        space=SPACE,
        tune_cfg={**settings, "n_trials": 3},
        random_paths=[],
        expert_paths=[str(shard)],
        out_yaml=str(tmp_path / "tuned.yaml"),
        summary_dir=str(tmp_path / "tune"),
    )
    assert again["study"] == tuned["study"]
    assert len(json.loads((tmp_path / "tune" / "summary.json").read_text())["trials"]) == 3
