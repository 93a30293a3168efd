"""Chapter-6 evaluation: every approach on the same trials, plus the inputs of Figs 6.8-6.10.

Trials come from reap.ch6.servoing.evaluation_trials(eval_seed): trial i is a
cluster of 2 + (i mod 4) mushrooms drawn from episode_rng(eval_seed, i), the same for
every approach and seed, so the rows of Table 6.2 are paired.  Each trial servos with
the model's predictor under Eq. 6.4 (delta = 1 mm) and then replays the expert's
manipulation segment; success = the target is still held after the lift.  A failed
trial's cause ("xy", "z", "other") is read from the true grasp-point error when
servoing ended; the cause written here is provisional (fixed thresholds), and Table 6.2
and the findings re-read it against the run's grasp envelope (reap.ch6.causes).

Outputs:
  eval.json        documented in `evaluate_ch6`.
  trace.npz        Fig 6.9: the agent rolled out from the expert demonstration's start
                   (same cluster, drift and light), beside the expert's own track.
  offline.npz      Fig 6.8: the model's predictions on the expert demonstration's frames,
                   offline (each step sees the demo's last 5 frames), with the truth.
  embeddings.npz   Fig 6.10: what the target-position decoder reads for every frame of
                   the expert demonstration, with its step index (empty for yolo-vs).
  visited.npz      every servo step of every trial: what the predictor said and what was
                   true there (`visited_states`), the closed-loop half of the diagnosis
                   (reap.ch6.diagnose).
One MLflow run (job "eval").
"""

from __future__ import annotations

import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from reap.ch6.data import load_expert_demo
from reap.ch6.env import GantryPickEnv
from reap.ch6.expert import expert_demo_rng
from reap.ch6.models import count_parameters
from reap.ch6.models.builder import load_checkpoint, model_from_checkpoint
from reap.ch6.predictors import baseline_predictor, make_predictor
from reap.ch6.records import trial_summary
from reap.ch6.servoing import HISTORY, MAX_SERVO_SECONDS, run_trials, servo_rollout
from reap.core.io import write_json_atomic, write_trace_atomic
from reap.core.provenance import evaluation_provenance
from reap.core.rounds import round_fields
from reap.core.seeding import seed_everything
from reap.core.tracking import maybe_tracked_run


def _windows(n: int, history: int) -> np.ndarray:
    """(n, history) indices of the last `history` steps at each step, padded with step 0."""
    k = np.arange(history)[None, :] - (history - 1)
    return np.maximum(np.arange(n)[:, None] + k, 0)


def offline_predictions(predictor, demo: dict, history: int = HISTORY, variant: str = "") -> dict:
    """Fig 6.8's input: the predictor on every frame of the demo, fed the demo's own history."""
    rgb, z = demo["obs"]["rgb"], demo["obs"]["z"]
    if hasattr(predictor, "reset"):
        predictor.reset()
    idx = _windows(len(rgb), history)
    pred = np.stack([np.asarray(predictor(rgb[w], z[w]), np.float64) for w in idx]) if len(rgb) else np.zeros((0, 3))
    return {
        "t": np.arange(len(rgb)) / float(demo["control_hz"]),
        "step": np.arange(len(rgb)),
        "prediction": pred,
        "target_rel": np.asarray(demo["targets"], np.float64),
        "phase": np.asarray(demo["phase"]).astype(str),
        "servo_steps": np.array(int(demo["servo_steps"])),
        "z": np.asarray(z, np.float64),
        "variant": np.array(variant),
    }


def demo_embeddings(model, demo: dict, variant: str) -> dict:
    frames = demo["obs"]["rgb"]
    emb = model.embed(frames).astype(np.float32) if hasattr(model, "embed_frames") else np.zeros((0, 0), np.float32)
    return {
        "embeddings": emb,
        "step": np.arange(len(emb), dtype=np.int64),
        "phase": np.asarray(demo["phase"][: len(emb)]).astype(str),
        "variant": np.array(variant),
    }


def _flat_trace(result: dict, demo: dict) -> dict:
    tr = result["trace"]
    out = {
        "t": tr["t"],
        "tcp": tr["tcp"],
        "yaw": tr["yaw"],
        "prediction": tr["prediction"],
        "target_rel": tr["target_rel"],
        "success": np.array(bool(result["success"])),
        "stopped": np.array(bool(result["stopped"])),
        "xy_error": np.array(result["xy_error"]),
        "z_error": np.array(result["z_error"]),
    }
    out.update({f"replay_{k}": np.asarray(v) for k, v in tr["replay"].items()})
    n = len(demo["actions"])
    out.update(
        {
            "expert_t": np.arange(n + 1) / float(demo["control_hz"]),
            "expert_tcp": np.asarray(demo["tcp"]),
            "expert_yaw": np.asarray(demo["yaw"]),
            "expert_success": np.array(bool(demo["success"])),
            "expert_servo_steps": np.array(int(demo["servo_steps"])),
            "expert_target_rel": np.asarray(demo["targets"], np.float64),
        }
    )
    return out


def visited_states(results: list[dict]) -> dict:
    """The servo steps of the trials, stacked: trial index, step, TCP (world, m), the
    prediction and the true grasp point relative to the gripper (gripper frame, m), and
    per trial whether the 1 mm rule ended servoing and whether it picked."""
    traces = [r["trace"] for r in results]
    steps = [len(tr["t"]) for tr in traces]
    return {
        "trial": np.concatenate([np.full(n, int(r["index"]), np.int64) for n, r in zip(steps, results)]),
        "step": np.concatenate([np.arange(n, dtype=np.int64) for n in steps]),
        "tcp": np.concatenate([tr["tcp"] for tr in traces]).reshape(-1, 3),
        "prediction": np.concatenate([tr["prediction"] for tr in traces]).reshape(-1, 3),
        "target_rel": np.concatenate([tr["target_rel"] for tr in traces]).reshape(-1, 3),
        "trial_index": np.array([int(r["index"]) for r in results], np.int64),
        "trial_stopped": np.array([bool(r["stopped"]) for r in results]),
        "trial_success": np.array([bool(r["success"]) for r in results]),
    }


def latency_ms(predictor, repeats: int = 20, warmup: int = 3, history: int = HISTORY) -> float:
    """Median wall time of one predictor call at batch 1 (a 5-frame history of random images)."""
    g = np.random.default_rng(0)
    images = g.integers(0, 256, size=(history, 56, 84, 3), dtype=np.uint8)
    z = np.full(history, 0.08, np.float32)
    for _ in range(warmup):
        predictor(images, z)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        predictor(images, z)
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def _trial_record(r: dict) -> dict:
    return {
        "index": int(r["index"]),
        "n_mushrooms": int(r["n_mushrooms"]),
        "success": bool(r["success"]),
        "stopped": bool(r["stopped"]),
        "servo_steps": int(r["servo_steps"]),
        "servo_seconds": float(r["servo_seconds"]),
        "xy_error": float(r["xy_error"]),
        "z_error": float(r["z_error"]),
        "cause": r["cause"],
        "outrooted": bool(r["outrooted"]),
    }


def _detector_metrics(model_path) -> dict | None:
    path = Path(model_path).with_name("train_metrics.json")
    if not path.is_file():
        return None
    return json.loads(path.read_text()).get("val")


def evaluate_ch6(
    variant: str,
    model_path,
    demo_path,
    trials: int,
    eval_seed: int,
    seed: int,
    out_json,
    trace_path=None,
    offline_path=None,
    embeddings_path=None,
    visited_path=None,
    *,
    max_servo_seconds: float = MAX_SERVO_SECONDS,
    threads: int = 1,
    latency_repeats: int = 20,
    track: bool = True,
    job: str = "eval",
    first_trial: int = 0,
    round_index: int = 0,
    plan: dict | None = None,
) -> dict:
    """Roll `trials` shared trials from ``first_trial`` on (one round of the evaluation,
    reap.core.rounds); write the round's record (``out_json``) and, in the round that holds
    trial 0, trace.npz, offline.npz and embeddings.npz (the expert demonstration's rollout,
    offline predictions and embeddings, Figs 6.8-6.10) and (given `visited_path`) visited.npz
    (every servo step of the round's trials).

    eval.json: chapter, variant, seed, model, demo, eval_seed, trials, max_servo_seconds,
    successes (0/1 per trial), cluster_sizes, causes_per_trial (null for a success),
    trial_results (index, n_mushrooms, success, stopped, servo_steps, servo_seconds,
    xy_error, z_error [m, true, when servoing ended; z > 0: too high], cause [provisional],
    outrooted), success_rate, per_cluster_size {n: trials, successes, success_rate},
    causes {xy, z, other}, stopped (trials the 1 mm rule ended), mean_abs_xy_error_mm,
    mean_abs_z_error_mm, inference_ms_batch1 (median predictor call), act_ms_mean,
    parameters, detector (yolo-vs: held-out AP@0.5, precision, recall), demo_rollout
    (success, stopped, xy/z error of the Fig 6.9 rollout), threads, wall_seconds.
    """
    wall0 = time.perf_counter()
    seed_everything(seed, torch_threads=threads)
    checkpoint = load_checkpoint(model_path)  # read once: the model and its training record
    model = model_from_checkpoint(checkpoint)
    predictor = make_predictor(model)
    demo = load_expert_demo(demo_path)
    segment = demo["segment"]
    params = {
        "model": str(model_path),
        "demo": str(demo_path),
        "trials": int(trials),
        "first_trial": int(first_trial),
        "eval_seed": int(eval_seed),
        "max_servo_seconds": float(max_servo_seconds),
        "threads": int(threads),
        "spec": model.spec,
    }
    env = GantryPickEnv()
    results, act_ms, rollouts = [], [], []
    try:
        inputs = {"model": [model_path], "demonstration": [demo_path]}
        with maybe_tracked_run(
            track,
            chapter="ch6",
            variant=variant,
            seed=int(seed),
            job=job,
            params=params,
            inputs=inputs,
            tags={"round": int(round_index)},
        ) as run:
            run.set_tags({"ch6_kind": model.spec["kind"]})
            last = int(first_trial) + int(trials)
            for i in tqdm(
                range(int(first_trial), last), desc=f"eval {variant} s{seed}", unit="trial", file=sys.stderr,
                mininterval=1.0,
            ):  # fmt: skip
                out = run_trials(
                    predictor, segment, eval_seed, last, env=env, indices=[i], max_servo_seconds=max_servo_seconds
                )["results"][0]
                act_ms.extend((np.asarray(out["act_seconds"]) * 1e3).tolist())
                results.append(_trial_record(out))
                rollouts.append({k: out[k] for k in ("index", "stopped", "success", "trace")})
            demo_run = servo_rollout(
                predictor,
                env,
                expert_demo_rng(demo["seed"]),
                segment=segment,
                n_mushrooms=demo["n_mushrooms"],
                max_servo_seconds=max_servo_seconds,
            )
            if trace_path:
                write_trace_atomic(trace_path, _flat_trace(demo_run, demo))
            if offline_path:
                write_trace_atomic(offline_path, offline_predictions(predictor, demo, variant=variant))
            if embeddings_path:
                write_trace_atomic(embeddings_path, demo_embeddings(model, demo, variant))
            if visited_path:
                write_trace_atomic(visited_path, visited_states(rollouts))
            result = {
                "chapter": "ch6",
                "variant": variant,
                "seed": int(seed),
                "model": str(model_path),
                "demo": str(demo_path),
                "eval_seed": int(eval_seed),
                "max_servo_seconds": float(max_servo_seconds),
                **trial_summary(results),
                "inference_ms_batch1": float(latency_ms(predictor, repeats=int(latency_repeats))),
                "act_ms_mean": float(np.mean(act_ms)) if act_ms else None,
                "parameters": count_parameters(model),
                "kind": model.spec["kind"],
                # Table 6.2's VQ and reconstruction columns, read from the model itself.
                "architecture": {
                    "kind": model.spec["kind"],
                    "vq": model.spec["kind"] == "vq",
                    "reconstruction": bool(model.spec.get("reconstruction", False)),
                },
                "detector": _detector_metrics(model_path) if model.spec["kind"] == "detector" else None,
                "demo_rollout": {
                    "success": bool(demo_run["success"]),
                    "stopped": bool(demo_run["stopped"]),
                    "xy_error": float(demo_run["xy_error"]),
                    "z_error": float(demo_run["z_error"]),
                    "servo_steps": int(demo_run["servo_steps"]),
                },
                "threads": int(threads),
                "torch_threads": torch.get_num_threads(),
                **round_fields(round_index, first_trial, plan),
                **evaluation_provenance(run, checkpoint.get("meta"), model=model),
            }
            result["wall_seconds"] = time.perf_counter() - wall0
            write_json_atomic(out_json, result)
            metrics = {
                "success_rate": result["success_rate"] or 0.0,
                "inference_ms_batch1": result["inference_ms_batch1"],
                **{f"failures_{c}": float(v) for c, v in result["causes"].items()},
                **{
                    f"success_rate_n{k}": v["success_rate"]
                    for k, v in result["per_cluster_size"].items()
                    if v["success_rate"] is not None
                },
            }
            run.log_metrics(metrics)
            for path in (out_json, trace_path, offline_path, embeddings_path, visited_path):
                if path:
                    run.log_artifact(path)
    finally:
        env.close()
    return result


def evaluate_ch6_baseline(
    name: str,
    demo_path,
    trials: int,
    eval_seed: int,
    out_json,
    *,
    max_servo_seconds: float = MAX_SERVO_SECONDS,
    track: bool = True,
) -> dict:
    """An image-free baseline of Table 6.2 (``reap.ch6.predictors.BASELINES``) on the same
    trials, through the same servo loop and replay; eval.json as ``evaluate_ch6`` writes it,
    less what needs a model (seed 0: the baseline is deterministic, one evaluation is all)."""
    wall0 = time.perf_counter()
    segment = load_expert_demo(demo_path)["segment"]
    params = {"baseline": name, "demo": str(demo_path), "trials": int(trials), "eval_seed": int(eval_seed),
              "max_servo_seconds": float(max_servo_seconds)}  # fmt: skip
    env = GantryPickEnv()
    try:
        predictor = baseline_predictor(name, env)
        with maybe_tracked_run(
            track, chapter="ch6", variant=name, seed=0, job="eval", params=params, inputs={"demonstration": [demo_path]}
        ) as run:
            run.set_tags({"ch6_kind": "baseline"})
            results = [
                _trial_record(r)
                for r in run_trials(
                    predictor, segment, eval_seed, trials, env=env, max_servo_seconds=max_servo_seconds
                )["results"]
            ]
            result = {
                "chapter": "ch6",
                "variant": name,
                "seed": 0,
                "model": None,
                "demo": str(demo_path),
                "eval_seed": int(eval_seed),
                "max_servo_seconds": float(max_servo_seconds),
                **trial_summary(results),
                "parameters": {"total": 0},
                "kind": "baseline",
                "architecture": {"kind": "baseline", "vq": False, "reconstruction": False},
                **evaluation_provenance(run, None),
                "wall_seconds": time.perf_counter() - wall0,
            }
            write_json_atomic(out_json, result)
            run.log_metrics({"success_rate": result["success_rate"] or 0.0})
            run.log_artifact(out_json)
    finally:
        env.close()
    return result
