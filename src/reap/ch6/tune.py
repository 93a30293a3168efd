"""Tuning a chapter-6 model: one Optuna study per learned variant (vq-rec, vq-norec, cnn-c2f).

Objective: `val_tp_error_mm`, the held-out grasp-point error after the last epoch
(reap.ch6.train), minimised; pruning reads it after every epoch.  It means the same for
every variant and every loss weighting, unlike the loss itself (whose scale changes with
beta and lambda).

Search-space keys name spec entries (reap.ch6.spec):
    train.lr, train.batch_size, train.weight_decay   (a key without a dot is train.<key>)
    loss.beta                                        (VQ variants)
    loss.lambda_rec                                  (vq-rec only: rejected for the others)
    augment.<key>, model.<...>                       as written
tuned.yaml's params use these full keys, ready for `apply_ch6_params` (ch6-train --tuned).
"""

from __future__ import annotations

from reap.core.tune.space import apply_params, spell_out

OBJECTIVE = "val_tp_error_mm"
SECTIONS = ("train", "loss", "augment", "model")


def spec_key(key: str) -> str:
    if "." not in key:
        return f"train.{key}"
    if key.split(".", 1)[0] not in SECTIONS:
        raise ValueError(f"search-space key {key!r} must start with one of {SECTIONS}")
    return key


def check_space(variant: str, space: dict) -> dict:
    """The space spelled out in full; loss weights the variant does not have are errors."""
    full = spell_out(space, spec_key)
    if "loss.lambda_rec" in full and variant != "vq-rec":
        raise ValueError(f"loss.lambda_rec is tuned for vq-rec only, not {variant}")
    if "loss.beta" in full and not variant.startswith("vq-"):
        raise ValueError(f"loss.beta has no effect on {variant} (no quantiser)")
    return full


def apply_ch6_params(spec: dict, params: dict) -> dict:
    """A copy of the spec with tuned parameters (keys as spec_key reads them) applied."""
    return apply_params(spec, {spec_key(k): v for k, v in params.items()})


def _objective(variant, spec, data_paths, seed, parent_run_id):
    from reap.ch6.train import train_ch6_variant
    from reap.core.tune.stage import training_objective

    return training_objective(
        variant,
        parent_run_id,
        monitor=OBJECTIVE,
        make_spec=lambda params: apply_ch6_params(spec, params),
        train=lambda trial_spec, scratch, **kw: train_ch6_variant(variant, trial_spec, data_paths, seed, scratch, **kw),
    )


def tune_ch6_variant(
    *, variant: str, spec: dict, space: dict, tune_cfg: dict, data_paths, out_yaml: str, summary_dir: str
) -> dict:
    """Run (or resume) the variant's study; write tuned.yaml and summary.json + history plot.

    tune_cfg: n_trials, seed, pruner (median | hyperband | none), storage, results_dir.
    """
    # Optuna only here: the config check reads check_space whenever Snakemake parses the workflow
    from reap.core.tune.stage import run_variant_study

    cfg = {"pruner": "median", **dict(tune_cfg)}
    full = check_space(variant, space)
    data_paths = [str(p) for p in data_paths]
    return run_variant_study(
        chapter="ch6",
        variant=variant,
        spec=spec,
        space=full,
        objective_name=OBJECTIVE,
        direction="minimize",
        tune_cfg=cfg,
        out_yaml=out_yaml,
        summary_dir=summary_dir,
        data_paths=data_paths,
        make_objective=lambda parent, seed: _objective(variant, spec, data_paths, seed, parent),
    )
