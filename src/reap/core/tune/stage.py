"""The tune job of any chapter: run (or resume) one variant's study, record it, write tuned.yaml."""

from __future__ import annotations

import contextlib
import json
import os
import socket
import tempfile
import zlib
from collections.abc import Callable, Iterator
from pathlib import Path

import optuna
import yaml

from reap.core.io import atomic_write_text, file_digest
from reap.core.tune.storage import default_storage
from reap.core.tune.study import run_study, study_name
from reap.core.tune.summary import best_params, plot_history, summary

# make_objective(parent_run_id, seed) -> objective(trial, params) for reap.core.tune.study.run_study
ObjectiveFactory = Callable[[str, int], Callable]


def pruning_report(trial: optuna.Trial, monitor: str) -> Callable[[int, dict], None]:
    """A training callback that reports ``row[monitor]`` after every epoch and prunes the
    trial when the study's pruner says so (the trainings stop on the exception)."""

    def report(epoch: int, row: dict) -> None:
        trial.report(float(row[monitor]), epoch)
        if trial.should_prune():
            raise optuna.TrialPruned(f"pruned at epoch {epoch} ({monitor} {row[monitor]:.4g})")

    return report


@contextlib.contextmanager
def trial_run(variant: str, trial: optuna.Trial, parent_run_id: str) -> Iterator[str]:
    """A scratch directory for one trial's training, inside an MLflow run nested under the study's."""
    from reap.core.tracking import nested_under

    with (
        tempfile.TemporaryDirectory(prefix=f"reap-tune-{variant}-") as scratch,
        nested_under(parent_run_id, {"job": "tune-trial", "trial": str(trial.number)}),
    ):
        yield scratch


def training_objective(
    variant: str,
    parent_run_id: str,
    *,
    make_spec: Callable[[dict], dict],
    train: Callable[..., dict],
    monitor: str,
    score: Callable[[dict, str], float] | None = None,
) -> Callable[[optuna.Trial, dict], float]:
    """The objective of a study whose trials each train one model.

    A trial's spec is ``make_spec(params)``; ``train(spec, scratch, callback=, run_name=)``
    trains it in a scratch directory inside the trial's nested MLflow run, reporting
    ``monitor`` after every epoch for pruning.  The trial's value is ``score(metrics,
    scratch)`` where given (a rollout, say), else ``metrics[monitor]``.
    """

    def objective(trial: optuna.Trial, params: dict) -> float:
        with trial_run(variant, trial, parent_run_id) as scratch:
            metrics = train(
                make_spec(params),
                scratch,
                callback=pruning_report(trial, monitor),
                run_name=f"{variant}-trial{trial.number}",
            )
            return float(score(metrics, scratch) if score is not None else metrics[monitor])

    return objective


# How the workflow hands config tune.storage to its tune jobs: in their environment, not
# their params or command lines, so moving the storage reruns nothing and a password in the
# URL stays out of the printed commands and Snakemake's records (workflow/rules/common.smk).
STORAGE_ENV = "REAP_TUNE_STORAGE"


def tune_storage(tune_cfg: dict) -> str:
    """The Optuna storage URL of a tune job: ``storage`` in its settings (a --tune JSON
    given by hand), else REAP_TUNE_STORAGE, else results_dir's optuna.db."""
    return (
        tune_cfg.get("storage")
        or os.environ.get(STORAGE_ENV)
        or default_storage(tune_cfg.get("results_dir", "results"))
    )


def safe_storage(url: str) -> str:
    """The storage URL without a password, for the record."""
    if "@" in url and "://" in url:
        scheme, rest = url.split("://", 1)
        return f"{scheme}://***@{rest.split('@', 1)[1]}"
    return url


def run_variant_study(
    *,
    chapter: str,
    variant: str,
    spec: dict,
    space: dict,
    objective_name: str,
    direction: str,
    tune_cfg: dict,
    make_objective: ObjectiveFactory,
    out_yaml: str,
    summary_dir: str,
    data_paths=(),
) -> dict:
    """One MLflow run for the study (trials nest under it), summary.json + history plot, tuned.yaml.

    tune_cfg: n_trials, seed, pruner, storage (see tune_storage), results_dir,
    batch (trials proposed together, default 1), worker_out (set: this job is one of the
    study's tune.workers workers; it runs trials and writes only that marker).
    data_paths: the files the trials train on; their content digests name the study.
    """
    from reap.core.tracking import tracked_run

    # Everything that changes what a trial scores or proposes names the study, so a rerun
    # with any of it changed starts afresh instead of resuming trials scored on the old one.
    identity = {
        "spec": spec,
        "data": [file_digest(p) for p in data_paths],
        "seed": int(tune_cfg["seed"]),
        "pruner": tune_cfg["pruner"],
    }
    batch = int(tune_cfg.get("batch") or 1)
    if batch != 1:  # batch 1 is the sequential study, named as it always was
        identity["batch"] = batch
    name = study_name(chapter, variant, space, objective_name, identity)
    storage = tune_storage(tune_cfg)
    seed = int(tune_cfg["seed"])
    # Each study draws its own proposals: the sampler seed combines tune.seed with the
    # study's name, so the variants do not all try the same points.
    sampler_seed = zlib.crc32(f"{seed}:{name}".encode())
    worker_out = tune_cfg.get("worker_out")
    params = {
        "study": name,
        "space": space,
        "objective": objective_name,
        "n_trials": tune_cfg["n_trials"],
        "pruner": tune_cfg["pruner"],
        "seed": seed,
        "sampler_seed": sampler_seed,
        "batch": batch,
        "spec": spec,
    }
    job, run_name = ("tune-worker", f"{variant}-study-worker") if worker_out else ("tune", f"{variant}-study")
    with tracked_run(chapter=chapter, variant=variant, seed=seed, job=job, params=params, run_name=run_name) as run:
        pid = os.getpid()
        study = run_study(
            name=name,
            storage=storage,
            space=space,
            n_trials=int(tune_cfg["n_trials"]),
            seed=sampler_seed,
            direction=direction,
            pruner=tune_cfg["pruner"],
            objective=_marking_worker(make_objective(run.run_id, seed), f"{socket.gethostname()}:{pid}"),
            batch=batch,
        )
        if worker_out:
            return _write_worker_marker(study, worker_out, f"{socket.gethostname()}:{pid}", safe_storage(storage))
        summary_dir = Path(summary_dir)
        summary_dir.mkdir(parents=True, exist_ok=True)
        result = {**summary(study), "objective": objective_name, "pruner": tune_cfg["pruner"]}
        summary_path = summary_dir / "summary.json"
        history_path = summary_dir / "history.png"
        atomic_write_text(summary_path, json.dumps(result, indent=2, sort_keys=True))
        plot_history(study, history_path, f"{chapter} {variant}: {objective_name} ({name})")
        run.log_metrics({"best_value": float(result["best_value"])})
        for path in (summary_path, history_path):
            run.log_artifact(path)
    tuned = {
        "chapter": chapter,
        "variant": variant,
        "study": name,
        "storage": safe_storage(storage),
        "objective": objective_name,
        "best_value": float(result["best_value"]),
        "params": best_params(study),
    }
    atomic_write_text(out_yaml, yaml.safe_dump(tuned, sort_keys=True))
    return tuned


def _marking_worker(objective: Callable, worker: str) -> Callable:
    """The objective, recording on each trial which worker (host:pid) ran it."""

    def marked(trial: optuna.Trial, params: dict) -> float:
        trial.set_user_attr("worker", worker)
        return objective(trial, params)

    return marked


def _write_worker_marker(study: optuna.Study, path: str, worker: str, storage: str) -> dict:
    """A worker job's output: which study it served and which trials it ran."""
    mine = [t.number for t in study.get_trials(deepcopy=False) if t.user_attrs.get("worker") == worker]
    marker = {"study": study.study_name, "storage": storage, "worker": worker, "trials": mine, "trials_run": len(mine)}
    atomic_write_text(path, json.dumps(marker, indent=2, sort_keys=True))
    return marker


def load_tuned(path: str | None) -> dict:
    """Best parameters from a tuned.yaml ({} when tuning is off)."""
    if not path:
        return {}
    return dict(yaml.safe_load(Path(path).read_text())["params"])
