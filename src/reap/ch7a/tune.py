"""Tuning a chapter-7a pipeline on one task: the thesis tuned approach-specific settings such as
BeT's number of action bins (as in chapter 5) with Optuna.  One study per (task, pipeline).

Search-space keys name a spec entry: ``head.n_bins`` or ``encoder.layers`` (the pipeline's
networks, stored as ``model.<key>``), ``train.lr`` or ``lr`` (training), ``model.<...>`` as
written.  The objective is the validation error of the executed actions (``val_action_mse``,
comparable across bin counts) or the validation loss (``val_loss``, not across bin counts),
after the trial's epochs; pruning reads it after every epoch.  Rollouts are not an
objective here: at this chapter's sizes one rollout costs more than a trial's training.
"""

from __future__ import annotations

from pathlib import Path

from reap.core.tune.space import apply_params, model_or_train_key, spell_out
from reap.core.tune.stage import run_variant_study, training_objective

DIRECTIONS = {"val_action_mse": "minimize", "val_loss": "minimize"}


spec_key = model_or_train_key  # the full dotted spec key a search-space key stands for


def apply_ch7a_params(spec: dict, params: dict) -> dict:
    """A copy of the pipeline's spec with tuned parameters applied."""
    return apply_params(spec, {spec_key(k): v for k, v in params.items()})


def tune_ch7a_pipeline(
    *, variant: str, spec: dict, space: dict, tune_cfg: dict, out_yaml: str, summary_dir: str, task: str,
    obs_path: str | Path,
) -> dict:  # fmt: skip
    """Run (or resume) the study of pipeline ``variant`` on ``task``; write tuned.yaml (full spec
    keys) and summary.json + history plot.

    ``tune_cfg``: n_trials, seed, pruner, objective (val_action_mse | val_loss), storage, results_dir.
    """
    pipeline = variant
    from reap.ch7a.train import train_ch7a_pipeline

    objective_name = tune_cfg.get("objective", "val_action_mse")
    if objective_name not in DIRECTIONS:
        raise ValueError(f"chapter-7a tune objective must be one of {sorted(DIRECTIONS)}, got {objective_name!r}")
    variant = f"{task}-{pipeline}"

    def make_objective(parent_run_id: str, seed: int):
        return training_objective(
            variant,
            parent_run_id,
            monitor=objective_name,
            make_spec=lambda params: apply_ch7a_params(spec, params),
            train=lambda trial_spec, scratch, **kw: train_ch7a_pipeline(
                task, pipeline, trial_spec, obs_path, seed, scratch, job="tune-trial", **kw
            ),
        )

    return run_variant_study(
        chapter="ch7a",
        variant=variant,
        spec=spec,
        space=spell_out(space, spec_key),
        objective_name=objective_name,
        direction=DIRECTIONS[objective_name],
        tune_cfg=tune_cfg,
        make_objective=make_objective,
        out_yaml=out_yaml,
        summary_dir=summary_dir,
        data_paths=[str(obs_path)],
    )
