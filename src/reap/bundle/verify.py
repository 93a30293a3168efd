"""Before a bundle leaves: does it behave as the trained policy did?

- **Parity**: the recorded observations of ``parity.npz`` through the runner (ONNX) and
  through the TorchScript graph, against the eager policy's commands (max abs error).
- **Closed loop**: the runner's ``drive`` loop, the one a robot controller runs, driving the
  chapter's simulated robot (``sim_robot.SimulatedRobot``) on the same evaluation trials
  the eager policy was scored on; the success per trial beside the eager one (equal for a
  deterministic policy, unless a difference of ~1e-7 tips a contact somewhere, which the
  report would show).
- **Latency**: one plan at batch 1 on one thread, onnxruntime against eager PyTorch.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import torch

from reap.bundle.adapters import adapter_for
from reap.bundle.runner import PolicyRunner, bundle_digest, drive, replay_parity, verify_bundle
from reap.core.benchmark import latency_ms
from reap.core.io import write_json_atomic


class TorchScriptRunner(PolicyRunner):
    """The runner's history, queue, sampler and servo law around the bundle's TorchScript
    graphs instead of ONNX, loaded as the ONNX ones are: only files SHA256SUMS lists, from the
    bytes whose sha256 was checked."""

    def __init__(self, directory, threads: int = 1):
        super().__init__(directory, threads)
        model = self.manifest["model"]
        self.graph = self._load(model["torchscript"])
        self.ts_denoiser = self._load(self.sampler["denoiser_torchscript"]) if self.sampler else None

    def _load(self, name: str):
        return torch.jit.load(io.BytesIO(self.bundle.read(name)))

    @torch.no_grad()
    def network(self, inputs: dict) -> np.ndarray:
        names = ("frames", "proprio") if self.uses_proprio else ("frames",)
        return self.graph(*(torch.from_numpy(inputs[k]) for k in names)).numpy()

    @torch.no_grad()
    def denoise(self, x: np.ndarray, t: int, cond: np.ndarray) -> np.ndarray:
        timestep = torch.tensor([t], dtype=torch.int64)
        return self.ts_denoiser(torch.from_numpy(x), timestep, torch.from_numpy(cond)).numpy()


def torchscript_parity(directory) -> float:
    return replay_parity(directory, runner=TorchScriptRunner(directory))["max_abs_error"]


def runner_latency_ms(runner: PolicyRunner) -> float:
    """Median wall time of one ``plan`` at batch 1, in ms."""
    rng = np.random.default_rng(0)
    frames = rng.integers(0, 256, size=(runner.obs_horizon, *runner.image_shape), dtype=np.uint8)
    proprio = rng.random((runner.obs_horizon, len(runner.manifest["observation"]["proprio"]["features"])))
    return latency_ms(lambda: runner.plan(frames, proprio), 1.0, warmup=5)["median"]


def closed_loop(directory, eval_record: dict, trials: int | None = None) -> dict:
    """The runner on the eager evaluation's first ``trials`` trials (all by default)."""
    eager = [int(s) for s in eval_record["successes"]]
    trials = len(eager) if trials is None else min(int(trials), len(eager))
    runner = PolicyRunner(directory)
    successes = []
    for robot in adapter_for(runner.manifest["chapter"]).robots(eval_record, trials):
        drive(runner, robot)
        successes.append(int(robot.success))
    return {
        "trials": trials,
        "bundle_successes": successes,
        "eager_successes": eager[:trials],
        "bundle_success_rate": float(np.mean(successes)) if successes else None,
        "eager_success_rate": float(np.mean(eager[:trials])) if trials else None,
        "trials_that_differ": [i for i, (a, b) in enumerate(zip(successes, eager, strict=False)) if a != b],
    }


def verify(bundle_dir, model_path, eval_json, out_json, *, trials: int | None = None) -> dict:
    """Parity, closed loop and latency of one bundle, written to ``out_json``."""
    torch.set_num_threads(1)
    manifest = verify_bundle(bundle_dir)
    eval_record = json.loads(Path(eval_json).read_text())
    onnx = replay_parity(bundle_dir)
    tolerance = float(manifest["parity"]["tolerance"])
    ts_error = torchscript_parity(bundle_dir)
    adapter = adapter_for(manifest["chapter"])
    policy, _ = adapter.load(model_path)
    adapter.prepare(policy, eval_record)
    report = {
        "policy_id": manifest["policy_id"],
        "bundle_sha256": bundle_digest(bundle_dir),  # what a robot's configuration pins (reap-policy --sha256)
        "parity": {
            "observations": onnx["observations"],
            "tolerance": tolerance,
            "onnx_max_abs_error": onnx["max_abs_error"],
            "torchscript_max_abs_error": ts_error,
            "ok": onnx["max_abs_error"] <= tolerance and ts_error <= tolerance,
        },
        "closed_loop": closed_loop(bundle_dir, eval_record, trials),
        "latency_ms_batch1_one_thread": {
            "onnxruntime": runner_latency_ms(PolicyRunner(bundle_dir)),
            "eager_pytorch": adapter.eager_latency_ms(policy),
        },
    }
    write_json_atomic(out_json, report)
    return report
