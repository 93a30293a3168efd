"""Chapter 4 training: the thesis's three-stage schedule for the VAE + BC policy.

    stage 1  random_vae  VAE on random-trajectory images     (skipped for "Expert only")
    stage 2  expert_vae  VAE on expert images (training episodes)
    stage 3  joint       encoder + BC head on expert data with L_BC only

Outputs in ``out_dir``: ``model.pt`` (see reap.ch4.models.vae_bc) and ``train_metrics.json``
(per-epoch losses per stage, the final validation BC loss, throughput).  Everything except
the ``timing`` block is a deterministic function of (data, spec, seed) on the CPU.  The run
is recorded as one MLflow run (job "train") through reap.core.tracking.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Unpack

import numpy as np
import torch

from reap.ch4 import loops
from reap.ch4.datasets import load_frames, split_episodes
from reap.ch4.models.vae_bc import VAEBC, ModelConfig, action_stats, count_parameters, save_checkpoint
from reap.ch4.spec import resolve_spec
from reap.core.seeding import derived_seed, make_generator
from reap.core.train import JobOptions, Recipe, TrainingJob

STAGES = ("random_vae", "expert_vae", "joint")
_SPLIT_TAG, _NOISE_TAG = 0x5911, 0x0015E
_SHOWN = {
    "random_vae": ("train_loss", "train_recon", "train_kl", "val_vae_loss"),
    "expert_vae": ("train_loss", "train_recon", "train_kl", "val_vae_loss"),
    "joint": ("train_bc_loss", "val_bc_loss"),
}
_LOGGED_DATA = (
    "n_train_frames",
    "n_val_frames",
    "n_train_episodes",
    "n_val_episodes",
    "n_failed_expert_episodes_excluded",
)


def _default_load_fn():
    from reap.core.hdf5 import load_images_actions

    return load_images_actions


def _tensor(a: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(a, dtype=np.float32))


def _stage(job: TrainingJob, name: str, model, loader, step, params, t: dict, validate, callback=None):
    """One stage through the core loop: Adam over the stage's ``params`` at ``lr`` (each stage
    starts a fresh one), the rows logged as ``<stage>/<figure>``; its rows and its timing."""
    fit = job.fit(
        model,
        Recipe(epochs=t["epochs"][name], lr=float(t["lr"])),
        loops.sized(loader),
        step,
        steps_per_epoch=len(loader),
        params=params,
        validate=validate,
        log_prefix=f"{name}/",
        callback=callback,
        desc=name,
        show=_SHOWN[name],
    )
    timing = fit.timing()
    return fit, {"seconds": fit.seconds, "samples": fit.samples, "samples_per_s": timing["samples_per_s"]}


def _vae_stage(job, name, model, images, val_images, t, seed, stage_idx) -> tuple[list, dict]:
    """Stage 1 or 2: L_VAE on ``images`` with the stage's own batch order and reparameterisation
    noise, scored on the held-out expert images."""
    kl = float(t["kl_weight"])
    loader = loops.make_loader((images,), t["batch_size"], make_generator(seed, stage_idx))
    step = loops.vae_step(model, kl, make_generator(seed, stage_idx, _NOISE_TAG))

    def validate() -> dict:
        return {"val_vae_loss": loops.eval_vae(model, val_images, kl, seed)}

    fit, timing = _stage(job, name, model, loader, step, loops.vae_parameters(model), t, validate)
    return fit.epochs, timing


def train_variant(
    variant: str,
    spec: dict,
    random_paths,
    expert_paths,
    seed: int,
    out_dir,
    *,
    load_fn: Callable | None = None,
    **options: Unpack[JobOptions],
) -> dict:
    """Train one chapter-4 variant and write ``model.pt`` and ``train_metrics.json``.

    ``options`` (reap.core.train.JobOptions): ``callback(epoch, val_bc_loss)`` is called after
    every joint epoch (epochs count from 1), raising from it stops training and marks the
    tracked run KILLED (for Optuna pruning); ``job`` and ``run_name`` label the MLflow run
    (e.g. job="tune" for Optuna trials); ``track=False`` records nothing.
    ``load_fn(paths, obs_key)`` defaults to reap.core.hdf5.load_images_actions.
    Returns the metrics written to train_metrics.json plus ``model_path``, ``metrics_path``
    and ``run_id``; ``val_bc_loss`` is the held-out BC loss after the last epoch.
    """
    resolved = resolve_spec(spec)
    t = resolved["train"]
    seed = int(seed)
    obs_key = resolved["observation"]
    load_fn = load_fn or _default_load_fn()
    random_paths = [str(p) for p in (random_paths or [])]
    expert_paths = [str(p) for p in expert_paths]
    pretrain = resolved["pretrain_random"]
    if pretrain and t["epochs"]["random_vae"] > 0 and not random_paths:
        raise ValueError(f"{variant}: pretrain_random is true but no random-trajectory data was given")
    callback = options.pop("callback", None)
    job = TrainingJob("ch4", variant, seed, out_dir, threads=t["threads"], **options)

    # A failed expert demonstration is no example to imitate: only mask/successful is read.
    expert = load_frames(expert_paths, obs_key, load_fn, filter_key="successful")
    n_failed = expert.excluded
    train_mask, val_mask = split_episodes(
        expert.episode, float(t["val_fraction"]), np.random.default_rng(derived_seed(seed, _SPLIT_TAG))
    )
    tr, va = expert.subset(train_mask), expert.subset(val_mask)
    del expert
    mean, std = action_stats(tr.actions)
    train_x, val_x = _tensor(tr.images), _tensor(va.images)
    train_a, val_a = _tensor((tr.actions - mean) / std), _tensor((va.actions - mean) / std)

    model = VAEBC(ModelConfig.from_train(t))
    model.to(job.device)
    metrics = {
        "chapter": "ch4",
        "variant": variant,
        "seed": seed,
        "observation": obs_key,
        "pretrain_random": pretrain,
        "spec": resolved,
        "data": {
            "random_paths": random_paths if pretrain else [],
            "expert_paths": expert_paths,
            "n_failed_expert_episodes_excluded": n_failed,
            "n_random_frames": 0,
            "n_train_frames": len(tr),
            "n_val_frames": len(va),
            "n_train_episodes": len(tr.sources),
            "n_val_episodes": len(va.sources),
            "val_episodes": [list(s) for s in va.sources],
        },
        "parameters": count_parameters(model),
        "stages": {s: {"skipped": False, "epochs": []} for s in STAGES},
        "timing": {},
    }
    logged = {"data": {k: metrics["data"][k] for k in _LOGGED_DATA}}
    inputs = {"train": expert_paths, "pretrain": random_paths if pretrain else []}
    with job.tracked(metrics, params=resolved, inputs=inputs, logged=logged):
        if pretrain:
            rnd = load_frames(random_paths, obs_key, load_fn) if t["epochs"]["random_vae"] > 0 else None
            if rnd is not None:
                metrics["data"]["n_random_frames"] = len(rnd)
                hist, timing = _vae_stage(job, "random_vae", model, _tensor(rnd.images), val_x, t, seed, 1)
                del rnd
                metrics["stages"]["random_vae"]["epochs"] = hist
                metrics["timing"]["random_vae"] = timing
        else:
            metrics["stages"]["random_vae"]["skipped"] = True

        hist, timing = _vae_stage(job, "expert_vae", model, train_x, val_x, t, seed, 2)
        metrics["stages"]["expert_vae"]["epochs"] = hist
        metrics["timing"]["expert_vae"] = timing

        loader = loops.make_loader((train_x, train_a), t["batch_size"], make_generator(seed, 3))

        def validate() -> dict:
            return {"val_bc_loss": loops.eval_bc(model, val_x, val_a)}

        # only the joint stage reports, with the figure tuning prunes on
        report = None if callback is None else lambda epoch, row: callback(epoch, row["val_bc_loss"])
        params = loops.bc_parameters(model)
        fit, timing = _stage(job, "joint", model, loader, loops.bc_step(model), params, t, validate, report)
        metrics["stages"]["joint"]["epochs"] = fit.epochs
        metrics["timing"]["joint"] = timing

        last = fit.last(validate)
        metrics["val_bc_loss"] = last["val_bc_loss"]
        metrics["best_val_bc_loss"] = fit.lowest("val_bc_loss", last)
        metrics["timing"]["total_seconds"] = job.seconds()
        metrics["device"] = job.device_name
        meta = {"chapter": "ch4", "variant": variant, "seed": seed, "spec": resolved, "provenance": job.run.provenance}
        return job.save(
            model,
            metrics,
            lambda path: save_checkpoint(path, model, obs_key, mean, std, meta=meta),
            summary={k: metrics[k] for k in ("val_bc_loss", "best_val_bc_loss")},
            spec=resolved,
        )
