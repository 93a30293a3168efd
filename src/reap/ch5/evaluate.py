"""Chapter-5 evaluation: every model on the same trials, 10 per mock-up, the held-out one included.

A trial is a pure function of (eval seed, index) (reap.ch5.rollout.evaluation_trials):
every variant and seed meets the same starts, mock-up yaws and lights, so differences
between rows of Table 5.1 are paired.  The policy acts at 3 Hz through RolloutAgent
(frame history; DP plans 16 actions and executes 8), its sampling generator restarted
from the model's seed before every trial, so one trial's outcome does not depend on which
trials ran before it.

Outputs: ``eval.json`` (documented in ``evaluate_ch5``), the agent's trace on trial 0
for Fig 5.7, and the embeddings of the frames the agent saw on the first trial(s), with
their step index, for Fig 5.9.  One MLflow run (job "eval").
"""

from __future__ import annotations

import dataclasses
import logging
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from reap.ch5.models import (
    RolloutAgent,
    count_parameters,
    inference_latency_ms,
    load_checkpoint,
    policy_from_checkpoint,
)
from reap.ch5.records import summarise
from reap.ch5.rollout import EVAL_CONTROL_HZ, EXPERT_RECORD_HZ, evaluation_trials, expert_trace_ch5, rollout_ch5
from reap.core.device import evaluated_on, resolve_device
from reap.core.io import write_json_atomic, write_trace_atomic
from reap.core.nn.heads import set_inference_steps as set_head_inference_steps
from reap.core.provenance import evaluation_provenance, run_provenance
from reap.core.rounds import round_fields
from reap.core.seeding import seed_everything
from reap.core.tracking import maybe_tracked_run
from reap.sims.xarm.pick import XArmPickConfig, XArmPickEnv

log = logging.getLogger(__name__)


class AgentPolicy:
    """rollout_ch5's policy interface (obs dict -> action, reset()) over a RolloutAgent.

    While ``record`` is on, the RGB frames the agent is given are kept, so the
    embeddings of Fig 5.9 are those of exactly what the policy saw.
    """

    def __init__(self, agent: RolloutAgent):
        self.agent = agent
        self.record = False
        self.frames: list[np.ndarray] = []

    def reset(self) -> None:
        self.agent.reset()
        self.frames = []

    def __call__(self, obs: dict) -> np.ndarray:
        if self.record:
            self.frames.append(np.asarray(obs["rgb"]).copy())
        return self.agent.step(obs)


def _trial_result(index: int, mockup_id: int, out: dict) -> dict:
    """One trial's line of eval.json, from rollout_ch5's or expert_trace_ch5's result."""
    return {
        "index": int(index),
        "mockup_id": int(mockup_id),
        "success": bool(out["success"]),
        "steps": int(out["steps"]),
        "seconds": float(out["seconds"]),
        "bond_broken": bool(out["bond_broken"]),
    }


def _trace_record(out: dict, mockup_id: int, trial: int) -> dict:
    """A trial's trace (.npz contents) with its outcome, mock-up and index (Fig 5.7)."""
    return {
        **out["trace"],
        "success": np.array(out["success"]),
        "mockup_id": np.array(mockup_id),
        "trial": np.array(trial),
    }


def set_inference_steps(policy, steps: int | None) -> int | None:
    """Denoising steps a Diffusion Policy runs per plan (None leaves the trained setting)."""
    used = set_head_inference_steps(policy.head, steps)
    if used is None and steps is not None:
        log.info("num_inference_steps ignored: %s is not a diffusion policy", policy.name)
    return used


def evaluate_ch5(
    variant: str,
    model_path: str,
    trials: int,
    eval_seed: int,
    out_json: str,
    trace_path: str | None,
    embeddings_path: str | None,
    seed: int,
    *,
    first_trial: int = 0,
    round_index: int = 0,
    plan: dict | None = None,
    max_seconds: float = 30.0,
    num_inference_steps: int | None = None,
    embedding_trials: int = 1,
    latency_repeats: int = 20,
    threads: int = 1,
    track: bool = True,
    job: str = "eval",
    config: XArmPickConfig | None = None,
) -> dict:
    """Roll the policy in ``model_path`` on ``trials`` shared trials from ``first_trial`` on
    (one round of the evaluation, reap.core.rounds); write the three outputs (the trace and
    the embeddings only in the round that holds trial 0).

    eval.json holds: chapter, variant, seed (training seed), model, eval_seed, trials,
    max_seconds, n_demonstrations (recorded demonstrations the model was trained and
    validated on), control_hz, num_inference_steps (DP, else null), successes (0/1 per
    trial), mockup_ids (per trial), trial_results (index, mockup_id, success, steps,
    seconds, bond_broken), success_rate, per_mockup {id: trials, successes,
    success_rate, held_out}, inference_ms_batch1 (median act() at batch 1, one plan),
    inference_ms_per_step (that, amortised over the executed actions), act_ms_mean (per
    control step during the rollouts), parameters (count_parameters), encoder_pretrained,
    encoder_weights, tags, threads, wall_seconds, provenance (this run's: commit, code,
    config and input hashes, MLflow run id), train_provenance (the model's training run's,
    from its checkpoint), device (where the policy ran: "cpu" or "cuda (<GPU name>)"), and the
    round's place: round, first_scene and round_plan (reap.core.rounds).
    The trace (.npz) is trial 0: t, x, y, z, yaw, close, success, mockup_id, trial.
    The embeddings (.npz): embeddings (T, D) float32, step (T,), trial (T,), mockup_id (T,).
    """
    wall0 = time.perf_counter()
    seed_everything(seed, torch_threads=threads)
    ckpt = load_checkpoint(model_path)
    policy = policy_from_checkpoint(ckpt).to(resolve_device())  # inputs follow it (Ch5Policy.act)
    n_demonstrations = (ckpt.get("meta") or {}).get("n_demonstrations")
    training = {k: (ckpt.get("meta") or {}).get(k) for k in ("epochs", "optimiser_steps")}
    steps_used = set_inference_steps(policy, num_inference_steps)
    agent = AgentPolicy(RolloutAgent(policy, seed=int(seed)))
    tags = policy.tags()
    config = config or XArmPickConfig()
    params = {
        "model": str(model_path),
        "trials": int(trials),
        "first_trial": int(first_trial),
        "eval_seed": int(eval_seed),
        "max_seconds": float(max_seconds),
        "num_inference_steps": steps_used,
        "embedding_trials": int(embedding_trials),
        "threads": int(threads),
        "spec": policy.spec,
    }
    env = XArmPickEnv(_with_seconds(config, max_seconds), render_images=True)
    results, act_ms, first_trace, embedded = [], [], None, []

    ctx = maybe_tracked_run(
        track,
        chapter="ch5",
        variant=variant,
        seed=int(seed),
        job=job,
        params=params,
        inputs={"model": [model_path]},
        tags={"round": int(round_index)},
    )
    try:
        with ctx as run:
            run.set_tags(tags)
            for trial in tqdm(
                evaluation_trials(eval_seed, trials, first=first_trial),
                desc=f"eval {variant} s{seed}",
                unit="trial",
                file=sys.stderr,
                mininterval=1.0,
            ):
                agent.record = trial.index < int(embedding_trials)
                out = rollout_ch5(agent, trial.mockup_id, trial.rng, max_seconds, env=env, control_hz=EVAL_CONTROL_HZ)
                results.append(_trial_result(trial.index, trial.mockup_id, out))
                act_ms.extend((np.asarray(out["act_seconds"]) * 1e3).tolist())
                if trial.index == 0:
                    first_trace = _trace_record(out, trial.mockup_id, 0)
                if agent.record and agent.frames:
                    embedded.append((trial.index, trial.mockup_id, np.stack(agent.frames)))

            latency = inference_latency_ms(policy, repeats=int(latency_repeats))
            successes = [int(r["success"]) for r in results]
            result = {
                "chapter": "ch5",
                "variant": variant,
                "seed": int(seed),
                "model": str(model_path),
                "eval_seed": int(eval_seed),
                "max_seconds": float(max_seconds),
                "n_demonstrations": n_demonstrations,
                "control_hz": EVAL_CONTROL_HZ,
                "num_inference_steps": steps_used,
                "exec_horizon": int(policy.exec_horizon),
                "pred_horizon": int(getattr(policy.head, "pred_horizon", policy.exec_horizon)),
                "successes": successes,
                "mockup_ids": [r["mockup_id"] for r in results],
                "trial_results": results,
                "inference_ms_batch1": float(latency),
                "inference_ms_per_step": float(latency) / int(policy.exec_horizon),
                "act_ms_mean": float(np.mean(act_ms)) if act_ms else None,
                "parameters": count_parameters(policy),
                "training": training,
                "encoder_pretrained": tags["encoder_pretrained"],
                "encoder_weights": tags["encoder_weights"],
                "tags": tags,
                "threads": int(threads),
                **round_fields(round_index, first_trial, plan),
                **evaluation_provenance(run, ckpt.get("meta"), model=policy),
            }
            result.update(summarise(result))
            if trace_path and int(first_trial) == 0:
                write_trace_atomic(trace_path, first_trace or {})
            if embeddings_path and int(first_trial) == 0:
                write_trace_atomic(embeddings_path, _embeddings(policy, embedded))
            result["wall_seconds"] = time.perf_counter() - wall0
            write_json_atomic(out_json, result)
            metrics = {
                "success_rate": result["success_rate"] or 0.0,
                "inference_ms_batch1": result["inference_ms_batch1"],
                "inference_ms_per_step": result["inference_ms_per_step"],
                "mean_steps": float(np.mean([r["steps"] for r in results])) if results else 0.0,
            }
            metrics.update(
                {
                    f"success_rate_mockup{k}": v["success_rate"]
                    for k, v in result["per_mockup"].items()
                    if v["success_rate"] is not None
                }
            )
            run.log_metrics(metrics)
            for path in (out_json, trace_path, embeddings_path):
                if path and Path(path).is_file():
                    run.log_artifact(path)
    finally:
        env.close()
    return result


def _with_seconds(config: XArmPickConfig, max_seconds: float) -> XArmPickConfig:
    return dataclasses.replace(config, max_seconds=float(max_seconds))


def _embeddings(policy, embedded: list) -> dict:
    """Fig 5.9's input: the decoder-input embedding of every recorded frame and its step."""
    if not embedded:
        return {
            "embeddings": np.zeros((0, int(getattr(policy, "embedding_dim", 0))), np.float32),
            "step": np.zeros(0, np.int64),
            "trial": np.zeros(0, np.int64),
            "mockup_id": np.zeros(0, np.int64),
        }
    emb = [policy.embed(frames).numpy().astype(np.float32) for _, _, frames in embedded]
    return {
        "embeddings": np.concatenate(emb),
        "step": np.concatenate([np.arange(len(f)) for _, _, f in embedded]).astype(np.int64),
        "trial": np.concatenate([np.full(len(f), i) for i, _, f in embedded]).astype(np.int64),
        "mockup_id": np.concatenate([np.full(len(f), m) for _, m, f in embedded]).astype(np.int64),
        "variant": np.array(policy.name),
    }


def evaluate_expert(trials: int, eval_seed: int, out_json: str, trace_path: str, *, max_seconds: float = 30.0) -> dict:
    """The rule-based expert on the shared trials: Table 5.1's reference row and Fig 5.7's trace.

    eval.json has the fields the table reads (variant "Expert", seed 0, successes,
    mockup_ids, trial_results, per_mockup, eval_seed, max_seconds, control_hz), so the
    expert is tabled like a policy; the trace (.npz) is trial 0's, as ``expert_trace``.
    """
    wall0 = time.perf_counter()
    results, first = [], None
    for trial in tqdm(
        evaluation_trials(eval_seed, trials), desc="eval expert", unit="trial", file=sys.stderr, mininterval=1.0
    ):
        res = expert_trace_ch5(trial.mockup_id, trial.rng, max_seconds)
        results.append(_trial_result(trial.index, trial.mockup_id, res))
        if trial.index == 0:
            first = _trace_record(res, trial.mockup_id, 0)
    successes = [int(r["success"]) for r in results]
    result = {
        "chapter": "ch5",
        "variant": "Expert",
        "seed": 0,
        "eval_seed": int(eval_seed),
        "max_seconds": float(max_seconds),
        "control_hz": EXPERT_RECORD_HZ,
        "successes": successes,
        "mockup_ids": [r["mockup_id"] for r in results],
        "trial_results": results,
        **summarise({"successes": successes, "trial_results": results}),
        "encoder_pretrained": "n/a",
        "tags": {},
        "wall_seconds": time.perf_counter() - wall0,
        # The expert trains nothing and reads no file: its record is the code and settings.
        "provenance": run_provenance("ch5", {"trials": trials, "eval_seed": eval_seed, "max_seconds": max_seconds}),
        "train_provenance": None,
        "device": evaluated_on(None),  # no network: the rule-based expert computes on the CPU
    }
    write_trace_atomic(trace_path, first or {})
    write_json_atomic(out_json, result)
    return result


def expert_trace(eval_seed: int, out: str, *, trial: int = 0, max_seconds: float = 30.0) -> dict:
    """The rule-based expert on evaluation trial ``trial`` (same layout): Fig 5.7's reference."""
    t = evaluation_trials(eval_seed, int(trial) + 1)[int(trial)]
    res = expert_trace_ch5(t.mockup_id, t.rng, max_seconds)
    write_trace_atomic(out, _trace_record(res, t.mockup_id, int(trial)))
    return {
        "success": bool(res["success"]),
        "steps": int(res["steps"]),
        "seconds": float(res["seconds"]),
        "mockup_id": int(t.mockup_id),
    }
