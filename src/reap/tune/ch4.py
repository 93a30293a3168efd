"""Tuning a chapter-4 variant: the objective and the tune job's outputs.

Objectives:
  val_loss  held-out BC loss of a full three-stage training (offline, cheap; default)
  rollout   success rate of that policy on `rollout_episodes` simulated episodes drawn
            from a *validation* episode seed, never the shared test episodes
"""

from __future__ import annotations

import json
import logging
import tempfile
import zlib
from pathlib import Path

import optuna
import yaml

from reap.analysis._io import atomic_write_text
from reap.tune.space import apply_params
from reap.tune.study import best_params, default_storage, plot_history, run_study, study_name, summary

log = logging.getLogger(__name__)
DIRECTIONS = {"val_loss": "minimize", "rollout": "maximize"}


def _objective(variant, spec, random_paths, expert_paths, seed, tune_cfg, parent_run_id):
    from reap.tracking import nested_under
    from reap.train.ch4 import train_variant

    def objective(trial: optuna.Trial, params: dict) -> float:
        trial_spec = apply_params(spec, params)

        def report(epoch: int, val_loss: float) -> None:
            if tune_cfg["objective"] == "val_loss":
                trial.report(val_loss, epoch)
                if trial.should_prune():
                    raise optuna.TrialPruned(f"pruned at epoch {epoch} (val BC loss {val_loss:.4f})")

        with tempfile.TemporaryDirectory(prefix=f"reap-tune-{variant}-") as scratch, \
                nested_under(parent_run_id, {"job": "tune-trial", "trial": str(trial.number)}):
            metrics = train_variant(variant, trial_spec, random_paths, expert_paths, seed, scratch, callback=report,
                                    run_name=f"{variant}-trial{trial.number}")
            if tune_cfg["objective"] == "val_loss":
                return float(metrics["val_bc_loss"])
            from reap.evaluate.ch4 import evaluate_policy

            result = evaluate_policy(
                variant=variant, model_path=metrics["model_path"], randomisation=spec["randomisation"],
                episodes=int(tune_cfg["rollout_episodes"]), episode_seed=int(tune_cfg["rollout_episode_seed"]),
                max_steps=int(tune_cfg["max_steps"]), out=str(Path(scratch) / "eval.json"),
                trace=str(Path(scratch) / "trace.npz"), seed=seed)
            return float(result["success_rate"])

    return objective


def tune_variant(*, variant: str, spec: dict, space: dict, tune_cfg: dict, random_paths, expert_paths,
                 out_yaml: str, summary_dir: str) -> dict:
    """Run (or resume) the variant's study, then write tuned.yaml and the study summary."""
    from reap.tracking import tracked_run

    objective_name = tune_cfg["objective"]
    name = study_name("ch4", variant, space, objective_name)
    storage = tune_cfg.get("storage") or default_storage(tune_cfg.get("results_dir", "results"))
    # Each study draws its own proposals: the sampler seed combines tune.seed with the
    # study's name, so the eight variants do not all try the same points.
    seed = int(tune_cfg["seed"])
    sampler_seed = zlib.crc32(f"{seed}:{name}".encode())
    summary_dir = Path(summary_dir)
    summary_dir.mkdir(parents=True, exist_ok=True)
    params = {"study": name, "space": space, "objective": objective_name, "n_trials": tune_cfg["n_trials"],
              "pruner": tune_cfg["pruner"], "seed": seed, "sampler_seed": sampler_seed, "spec": spec}
    with tracked_run(chapter="ch4", variant=variant, seed=seed, job="tune", params=params,
                     run_name=f"{variant}-study") as run:
        study = run_study(name=name, storage=storage, space=space, n_trials=int(tune_cfg["n_trials"]), seed=sampler_seed,
                          direction=DIRECTIONS[objective_name], pruner=tune_cfg["pruner"],
                          objective=_objective(variant, spec, random_paths, expert_paths, seed, tune_cfg, run.run_id))
        result = summary(study)
        summary_path = summary_dir / "summary.json"
        atomic_write_text(summary_path, json.dumps(result, indent=2, sort_keys=True))
        plot_history(study, summary_dir / "history.png", f"ch4 {variant}: {objective_name} ({name})")
        run.log_metrics({"best_value": float(result["best_value"])})
        for path in (summary_path, summary_dir / "history.png"):
            run.log_artifact(path)
    tuned = {"chapter": "ch4", "variant": variant, "study": name, "storage": _safe_storage(storage),
             "objective": objective_name, "best_value": float(result["best_value"]), "params": best_params(study)}
    atomic_write_text(out_yaml, yaml.safe_dump(tuned, sort_keys=True))
    return tuned


def _safe_storage(url: str) -> str:
    """The storage URL without a password, for the record."""
    if "@" in url and "://" in url:
        scheme, rest = url.split("://", 1)
        return f"{scheme}://***@{rest.split('@', 1)[1]}"
    return url


def load_tuned(path: str | None) -> dict:
    """Best parameters from a tuned.yaml ({} when tuning is off)."""
    if not path:
        return {}
    return dict(yaml.safe_load(Path(path).read_text())["params"])
