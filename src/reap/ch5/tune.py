"""Tuning a chapter-5 variant: the thesis chose approach-specific settings, such as BeT's
action bins, by Bayesian optimisation with Optuna (§5.4).  One study per variant.

Search-space keys (config) name a spec entry:
    head.n_bins, bottleneck.beta, bottleneck.codebook_size, encoder.channels
                         -> the architecture (stored as model.<key>)
    train.lr, lr         -> training settings (a key without a dot is train.<key>)
    model.<...>          -> as written

Objectives:
  val_loss        held-out training loss after the last epoch.  Only for spaces that do
                  not change what the loss measures (not BeT's n_bins: a focal loss over
                  more bins is a different number).
  val_action_mse  held-out error of the executed actions (normalised units), comparable
                  across every setting and head; the default.
  rollout         success rate on ``rollout_trials`` trials of a *validation* trial seed
                  (``rollout_eval_seed``), never the test trials of Table 5.1.
Pruning reads the chosen validation figure after every epoch (rollout: val_action_mse).
"""

from __future__ import annotations

import logging
from pathlib import Path

from reap.core.tune.space import apply_params, model_or_train_key, spell_out
from reap.core.tune.stage import run_variant_study, training_objective

log = logging.getLogger(__name__)
DIRECTIONS = {"val_loss": "minimize", "val_action_mse": "minimize", "rollout": "maximize"}
DEFAULT_OBJECTIVE = "val_action_mse"


spec_key = model_or_train_key  # the full dotted spec key a search-space key stands for


def full_space(space: dict) -> dict:
    """The search space with every key spelled out in full (the study's parameter names)."""
    return spell_out(space, spec_key)


def apply_ch5_params(spec: dict, params: dict) -> dict:
    """A copy of the chapter-5 spec with tuned parameters applied (keys as spec_key reads them)."""
    return apply_params(spec, {spec_key(k): v for k, v in params.items()})


def _objective(variant, spec, data_paths, seed, tune_cfg, parent_run_id):
    from reap.ch5.train import train_ch5_variant

    name = tune_cfg["objective"]

    def rollout_success(metrics: dict, scratch: str) -> float:
        """Success on the validation trials (never Table 5.1's), of the trial's model."""
        from reap.ch5.evaluate import evaluate_ch5

        result = evaluate_ch5(
            variant,
            metrics["model_path"],
            int(tune_cfg["rollout_trials"]),
            int(tune_cfg["rollout_eval_seed"]),
            str(Path(scratch) / "eval.json"),
            str(Path(scratch) / "trace.npz"),
            str(Path(scratch) / "emb.npz"),
            seed,
            max_seconds=float(tune_cfg["max_seconds"]),
            num_inference_steps=tune_cfg.get("num_inference_steps"),
            embedding_trials=0,
            latency_repeats=1,
        )
        return float(result["success_rate"])

    return training_objective(
        variant,
        parent_run_id,
        monitor="val_action_mse" if name == "rollout" else name,
        make_spec=lambda params: apply_ch5_params(spec, params),
        train=lambda trial_spec, scratch, **kw: train_ch5_variant(variant, trial_spec, data_paths, seed, scratch, **kw),
        score=rollout_success if name == "rollout" else None,
    )


def tune_ch5_variant(
    *, variant: str, spec: dict, space: dict, tune_cfg: dict, data_paths, out_yaml: str, summary_dir: str
) -> dict:
    """Run (or resume) the variant's study; write tuned.yaml and summary.json + history plots.

    ``tune_cfg``: n_trials, seed, pruner (median | hyperband | none), objective (see
    DIRECTIONS; default val_action_mse), storage (RDB URL; default REAP_TUNE_STORAGE,
    else a SQLite file in results_dir: reap.core.tune.stage.tune_storage), results_dir; for rollout also rollout_trials, rollout_eval_seed and
    optionally max_seconds, num_inference_steps.  tuned.yaml's ``params`` use full spec
    keys (model.head.n_bins, train.lr), ready for apply_ch5_params.
    """
    tune_cfg = _settings(tune_cfg)
    objective_name = tune_cfg["objective"]
    if objective_name not in DIRECTIONS:
        raise ValueError(f"tune objective must be one of {sorted(DIRECTIONS)}, got {objective_name!r}")
    if objective_name == "rollout" and tune_cfg.get("rollout_eval_seed") is None:
        raise ValueError("the rollout objective needs rollout_eval_seed (a validation seed, not the test one)")
    if objective_name == "rollout" and tune_cfg.get("max_seconds") is None:
        raise ValueError("the rollout objective needs max_seconds (the trials' time limit, ch5.eval.max_seconds)")
    space = full_space(space)
    if objective_name == "val_loss" and "model.head.n_bins" in space:
        log.warning(
            "%s: tuning head.n_bins on val_loss compares focal losses over different numbers of "
            "bins; val_action_mse compares the same quantity for every bin count",
            variant,
        )
    data_paths = [str(p) for p in data_paths]
    return run_variant_study(
        chapter="ch5",
        variant=variant,
        spec=spec,
        space=space,
        objective_name=objective_name,
        direction=DIRECTIONS[objective_name],
        tune_cfg=tune_cfg,
        out_yaml=out_yaml,
        summary_dir=summary_dir,
        data_paths=data_paths,
        make_objective=lambda parent, seed: _objective(variant, spec, data_paths, seed, tune_cfg, parent),
    )


def _settings(tune_cfg: dict) -> dict:
    """Defaults filled in; chapter 4's names for the rollout settings are read as well.

    (rollout_episodes -> rollout_trials, rollout_episode_seed -> rollout_eval_seed), so one
    settings block can serve both chapters.
    """
    cfg = {"objective": DEFAULT_OBJECTIVE, "pruner": "median", **dict(tune_cfg)}
    for ours, theirs in (("rollout_trials", "rollout_episodes"), ("rollout_eval_seed", "rollout_episode_seed")):
        if cfg.get(ours) is None and cfg.get(theirs) is not None:
            cfg[ours] = cfg[theirs]
    return cfg
