"""The device check's bundle (reap.core.device_check): a model trained on the device, then
exported and replayed as a robot controller would run it, on the CPU.

A chapter-5 policy (the profile's bundled chapter-5 row, else ConvVQDense) takes a few
optimiser steps on the device on random windows, is saved as ch5-train saves it, evaluated
on one shared trial on the CPU, exported (`reap bundle-export`'s code) and replayed by the
bundle's own runner (onnxruntime, no torch): its commands must match the eager policy's
within the manifest's tolerance.  What this shows is the path from a GPU's weights to the
robot's runner, not what the policy learned: its weights come from a few steps on noise.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

FALLBACK_VARIANT = "ConvVQDense"
PARITY_SECONDS = 2.0  # of the one evaluation trial the parity record holds


def bundled_ch5_variant(config) -> str:
    from reap.bundle.config import bundle_policies

    bundled = [variant for chapter, variant, _ in bundle_policies(config) if chapter == "ch5"]
    return bundled[0] if bundled else FALLBACK_VARIANT


def bundle_replay(config, device, steps: int, workdir: str | Path) -> dict:
    """Train, save, evaluate, export and replay (see the module docstring) under ``workdir``."""
    from reap.bundle.export import export_bundle
    from reap.bundle.runner import replay_parity
    from reap.ch5.benchmark import training_case
    from reap.ch5.evaluate import evaluate_ch5
    from reap.ch5.models import save_checkpoint
    from reap.core.device_check import train_case

    variant = bundled_ch5_variant(config)
    case = training_case(config, variant)
    losses, policy, _ = train_case(case, device, steps)
    policy = policy.cpu().eval()
    # The standardisation ch5-train would fit from demonstrations: the scale of the xArm's
    # per-step motions (m, rad) and of its proprioception.
    policy.set_action_stats(np.zeros(policy.action_dim), np.full(policy.action_dim, 0.01))
    policy.set_proprio_stats(np.zeros(policy.proprio_dim), np.ones(policy.proprio_dim))
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    model = workdir / "model.pt"
    save_checkpoint(model, policy, meta={"variant": variant, "device": str(device), "losses": losses})
    eval_json = workdir / "eval.json"
    settings = config["ch5"]["eval"]
    evaluate_ch5(
        variant, str(model), 1, int(settings["eval_seed"]), str(eval_json), None, None, 0,
        max_seconds=PARITY_SECONDS, num_inference_steps=settings["num_inference_steps"], latency_repeats=1, track=False,
    )  # fmt: skip
    policy_id = f"ch5/{variant}/seed0"
    manifest = export_bundle(
        model, eval_json, workdir / "bundle", policy_id, parity_episodes=1, parity_seconds=PARITY_SECONDS
    )
    parity = replay_parity(workdir / "bundle")
    tolerance = float(manifest["parity"]["tolerance"])
    return {
        "policy_id": policy_id,
        "trained_on": str(device),
        "steps": steps,
        "observations": parity["observations"],
        "max_abs_error": parity["max_abs_error"],
        "tolerance": tolerance,
        "ok": bool(parity["observations"] > 0 and parity["max_abs_error"] <= tolerance),
    }
