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

import json
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from reap.ch4 import loops
from reap.ch4.datasets import load_frames, split_episodes
from reap.ch4.models.vae_bc import VAEBC, ModelConfig, action_stats, count_parameters, save_checkpoint
from reap.ch4.spec import resolve_spec
from reap.core.device import describe, resolve_device
from reap.core.io import atomic_write_text
from reap.core.seeding import derived_seed, make_generator, seed_everything
from reap.core.tracking import maybe_tracked_run

STAGES = ("random_vae", "expert_vae", "joint")
_SPLIT_TAG, _NOISE_TAG = 0x5911, 0x0015E


def _default_load_fn():
    from reap.core.hdf5 import load_images_actions

    return load_images_actions


def _bar(desc: str, total: int):
    return tqdm(total=total, desc=desc, file=sys.stderr, mininterval=1.0, dynamic_ncols=True, leave=False)


def _tensor(a: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(a, dtype=np.float32))


def _vae_stage(name, model, images, val_images, t, seed, stage_idx, run) -> tuple[list, dict]:
    epochs = t["epochs"][name]
    opt = torch.optim.Adam(loops.vae_parameters(model), lr=float(t["lr"]))
    loader = loops.make_loader((images,), t["batch_size"], make_generator(seed, stage_idx))
    noise = make_generator(seed, stage_idx, _NOISE_TAG)
    history, seconds, samples = [], 0.0, 0
    with _bar(name, epochs * len(loader)) as bar:
        for epoch in range(1, epochs + 1):
            t0 = time.perf_counter()
            tr = loops.train_vae_epoch(model, loader, opt, float(t["kl_weight"]), noise, bar)
            seconds += time.perf_counter() - t0
            samples += tr["samples"]
            val = loops.eval_vae(model, val_images, float(t["kl_weight"]), seed)
            row = {
                "epoch": epoch,
                "train_loss": tr["loss"],
                "train_recon": tr["recon"],
                "train_kl": tr["kl"],
                "val_vae_loss": val,
            }
            history.append(row)
            run.log_metrics({f"{name}/{k}": v for k, v in row.items() if k != "epoch"}, step=epoch)
            bar.write(
                f"[{name}] epoch {epoch}/{epochs} loss {tr['loss']:.5g} "
                f"(recon {tr['recon']:.5g}, kl {tr['kl']:.5g}) val {val:.5g}",
                file=sys.stderr,
            )
    return history, {
        "seconds": seconds,
        "samples": samples,
        "samples_per_s": samples / seconds if seconds > 0 else None,
    }


def _joint_stage(model, train_x, train_a, val_x, val_a, t, seed, run, callback) -> tuple[list, dict]:
    epochs = t["epochs"]["joint"]
    opt = torch.optim.Adam(loops.bc_parameters(model), lr=float(t["lr"]))
    loader = loops.make_loader((train_x, train_a), t["batch_size"], make_generator(seed, 3))
    history, seconds, samples = [], 0.0, 0
    with _bar("joint", epochs * len(loader)) as bar:
        for epoch in range(1, epochs + 1):
            t0 = time.perf_counter()
            tr = loops.train_bc_epoch(model, loader, opt, bar)
            seconds += time.perf_counter() - t0
            samples += tr["samples"]
            val = loops.eval_bc(model, val_x, val_a)
            row = {"epoch": epoch, "train_bc_loss": tr["loss"], "val_bc_loss": val}
            history.append(row)
            run.log_metrics({"joint/train_bc_loss": tr["loss"], "joint/val_bc_loss": val}, step=epoch)
            bar.write(f"[joint] epoch {epoch}/{epochs} bc {tr['loss']:.5g} val {val:.5g}", file=sys.stderr)
            if callback is not None:
                callback(epoch, val)  # may raise (e.g. optuna.TrialPruned) to stop early
    return history, {
        "seconds": seconds,
        "samples": samples,
        "samples_per_s": samples / seconds if seconds > 0 else None,
    }


def train_variant(
    variant: str,
    spec: dict,
    random_paths,
    expert_paths,
    seed: int,
    out_dir,
    *,
    callback: Callable[[int, float], None] | None = None,
    load_fn: Callable | None = None,
    track: bool = True,
    job: str = "train",
    run_name: str | None = None,
) -> dict:
    """Train one chapter-4 variant and write ``model.pt`` and ``train_metrics.json``.

    ``callback(epoch, val_bc_loss)`` is called after every joint epoch (epochs count from 1);
    raising from it stops training and marks the tracked run KILLED (for Optuna pruning).
    ``load_fn(paths, obs_key)`` defaults to reap.core.hdf5.load_images_actions.
    ``job`` and ``run_name`` label the MLflow run (e.g. job="tune" for Optuna trials);
    ``track=False`` records nothing.
    Returns the metrics written to train_metrics.json plus ``model_path``, ``metrics_path``
    and ``run_id``; ``val_bc_loss`` is the held-out BC loss after the last epoch.
    """
    wall0 = time.perf_counter()
    resolved = resolve_spec(spec)
    t = resolved["train"]
    seed = int(seed)
    obs_key = resolved["observation"]
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    load_fn = load_fn or _default_load_fn()
    random_paths = [str(p) for p in (random_paths or [])]
    expert_paths = [str(p) for p in expert_paths]
    pretrain = resolved["pretrain_random"]
    if pretrain and t["epochs"]["random_vae"] > 0 and not random_paths:
        raise ValueError(f"{variant}: pretrain_random is true but no random-trajectory data was given")

    seed_everything(seed, torch_threads=t["threads"])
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

    model = VAEBC(ModelConfig(channels=tuple(t["channels"]), latent_dim=t["latent_dim"], hidden=tuple(t["hidden"])))
    device = resolve_device()  # REAP_DEVICE (config `device`)
    model.to(device)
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

    inputs = {"train": expert_paths, "pretrain": random_paths if pretrain else []}
    with maybe_tracked_run(
        track, chapter="ch4", variant=variant, seed=seed, job=job, params=resolved, run_name=run_name, inputs=inputs
    ) as run:
        metrics["provenance"] = run.provenance
        run.log_params(
            {
                "data": {
                    k: metrics["data"][k]
                    for k in (
                        "n_train_frames",
                        "n_val_frames",
                        "n_train_episodes",
                        "n_val_episodes",
                        "n_failed_expert_episodes_excluded",
                    )
                }
            }
        )
        if pretrain:
            rnd = load_frames(random_paths, obs_key, load_fn) if t["epochs"]["random_vae"] > 0 else None
            if rnd is not None:
                metrics["data"]["n_random_frames"] = len(rnd)
                hist, timing = _vae_stage("random_vae", model, _tensor(rnd.images), val_x, t, seed, 1, run)
                del rnd
                metrics["stages"]["random_vae"]["epochs"] = hist
                metrics["timing"]["random_vae"] = timing
        else:
            metrics["stages"]["random_vae"]["skipped"] = True

        hist, timing = _vae_stage("expert_vae", model, train_x, val_x, t, seed, 2, run)
        metrics["stages"]["expert_vae"]["epochs"] = hist
        metrics["timing"]["expert_vae"] = timing

        hist, timing = _joint_stage(model, train_x, train_a, val_x, val_a, t, seed, run, callback)
        metrics["stages"]["joint"]["epochs"] = hist
        metrics["timing"]["joint"] = timing

        val_losses = [row["val_bc_loss"] for row in hist] or [loops.eval_bc(model, val_x, val_a)]
        metrics["val_bc_loss"] = val_losses[-1]
        metrics["best_val_bc_loss"] = min(val_losses)
        metrics["timing"]["total_seconds"] = time.perf_counter() - wall0

        metrics["device"] = describe(device)
        model.to("cpu")  # checkpoints load anywhere, a robot's CPU included
        model_path = out_dir / "model.pt"
        metrics_path = out_dir / "train_metrics.json"
        save_checkpoint(
            model_path,
            model,
            obs_key,
            mean,
            std,
            meta={"chapter": "ch4", "variant": variant, "seed": seed, "spec": resolved, "provenance": run.provenance},
        )
        atomic_write_text(metrics_path, json.dumps(metrics, indent=2, sort_keys=True) + "\n")
        run.log_metrics({"val_bc_loss": metrics["val_bc_loss"], "best_val_bc_loss": metrics["best_val_bc_loss"]})
        run.log_checkpoint(model_path)
        run.log_artifact(metrics_path)
        run.log_dict(resolved, "spec.json")

    return {
        **metrics,
        "model_path": str(model_path),
        "metrics_path": str(metrics_path),
        "run_id": getattr(run, "run_id", None),
    }
