"""Tuning a chapter-4 variant: the objective and the tune job's outputs.

Objectives:
  val_loss  held-out BC loss of a full three-stage training (offline, cheap; default)
  rollout   success rate of that policy on `rollout_episodes` simulated episodes drawn
            from a *validation* episode seed, never the shared test episodes
"""

from __future__ import annotations

import logging
import tempfile
from pathlib import Path

import optuna

from reap.core.tune.space import apply_params
from reap.core.tune.stage import run_variant_study

log = logging.getLogger(__name__)
DIRECTIONS = {"val_loss": "minimize", "rollout": "maximize"}


def _objective(variant, spec, random_paths, expert_paths, seed, tune_cfg, parent_run_id):
    from reap.ch4.train import train_variant
    from reap.core.tracking import nested_under

    def objective(trial: optuna.Trial, params: dict) -> float:
        trial_spec = apply_params(spec, params)

        def report(epoch: int, val_loss: float) -> None:
            if tune_cfg["objective"] == "val_loss":
                trial.report(val_loss, epoch)
                if trial.should_prune():
                    raise optuna.TrialPruned(f"pruned at epoch {epoch} (val BC loss {val_loss:.4f})")

        with (
            tempfile.TemporaryDirectory(prefix=f"reap-tune-{variant}-") as scratch,
            nested_under(parent_run_id, {"job": "tune-trial", "trial": str(trial.number)}),
        ):
            metrics = train_variant(
                variant,
                trial_spec,
                random_paths,
                expert_paths,
                seed,
                scratch,
                callback=report,
                run_name=f"{variant}-trial{trial.number}",
            )
            if tune_cfg["objective"] == "val_loss":
                return float(metrics["val_bc_loss"])
            from reap.ch4.evaluate import evaluate_policy

            result = evaluate_policy(
                variant=variant,
                model_path=metrics["model_path"],
                randomisation=spec["randomisation"],
                episodes=int(tune_cfg["rollout_episodes"]),
                episode_seed=int(tune_cfg["rollout_episode_seed"]),
                max_steps=int(tune_cfg["max_steps"]),
                out=str(Path(scratch) / "eval.json"),
                trace=str(Path(scratch) / "trace.npz"),
                seed=seed,
            )
            return float(result["success_rate"])

    return objective


def tune_variant(
    *,
    variant: str,
    spec: dict,
    space: dict,
    tune_cfg: dict,
    random_paths,
    expert_paths,
    out_yaml: str,
    summary_dir: str,
) -> dict:
    """Run (or resume) the variant's study, then write tuned.yaml and the study summary."""
    objective_name = tune_cfg["objective"]
    return run_variant_study(
        chapter="ch4",
        variant=variant,
        spec=spec,
        space=space,
        objective_name=objective_name,
        direction=DIRECTIONS[objective_name],
        tune_cfg=tune_cfg,
        out_yaml=out_yaml,
        summary_dir=summary_dir,
        data_paths=list(random_paths) + list(expert_paths),
        make_objective=lambda parent, seed: _objective(
            variant, spec, random_paths, expert_paths, seed, tune_cfg, parent
        ),
    )
