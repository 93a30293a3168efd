"""Export a trained policy as a bundle a robot controller loads without reap or torch.

The network is traced once with everything between the robot's readings and its command
inside the graph: the proprioceptive features' standardisation, the encoder, the VQ
codebook (a lookup in the graph), the head and the actions' de-standardisation.  What the
runner does outside the graph is only what a controller must do anyway: scale the uint8
image to [0, 1], compute the proprioceptive features, keep the frame history and the
queue of planned actions (``runner.py``, copied into the bundle).

Chapter 5's deterministic policies (the dense head: ConvDense, ConvVQDense, ...) are
supported.  Sampling heads (BeT's bins, Diffusion Policy's denoising loop) need the
runner to draw noise and loop over the exported denoiser; they are refused with a clear
error rather than exported with behaviour the runner would not reproduce.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
import warnings
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import torch
from torch import nn

from reap.bundle import runner as bundle_runner
from reap.bundle import xarm_driver
from reap.ch5.evaluate import AgentPolicy
from reap.ch5.models.builder import load_checkpoint, policy_from_checkpoint
from reap.ch5.models.policy import Ch5Policy, RolloutAgent
from reap.ch5.rollout import EVAL_CONTROL_HZ, evaluation_trials, rollout_ch5
from reap.core.tables import wilson_interval
from reap.sims.xarm.pick import IMAGE_HEIGHT, IMAGE_WIDTH, XArmPickConfig
from reap.sims.xarm.proprio import PROPRIO_FEATURES

ONNX_FILE, TORCHSCRIPT_FILE, PARITY_FILE, CARD_FILE = "policy.onnx", "policy.ts", "parity.npz", "README.md"
RUNNER_FILE, DRIVER_FILE = "runner.py", "xarm_driver.py"  # robot-side code, copied in
OPSET = 17
PARITY_TOLERANCE = 1e-4  # max abs difference of a deterministic head's commands, robot units
OBSERVATION_KEYS = ("rgb", "ee_pos", "ee_yaw", "grip")
DETERMINISTIC_HEADS = ("dense",)
ACTION_NAMES = ["v_x", "v_y", "v_z", "omega_yaw", "close"]
ACTION_UNITS = ["m/s", "m/s", "m/s", "rad/s", "trigger (closed above close_threshold)"]
FEATURE_NAMES = {"z": ["z"], "yaw": ["sin(yaw)", "cos(yaw)"], "grip": ["grip"]}


class BundleExportError(ValueError):
    """A policy that cannot be bundled faithfully."""


class Ch5Graph(nn.Module):
    """(frames (1, T, 3, H, W) in [0, 1], raw proprio features (1, T, P)) -> actions (1, H_a, A)
    in robot units: the whole of ``Ch5Policy.act`` but the history and the uint8 scaling."""

    def __init__(self, policy: Ch5Policy):
        super().__init__()
        self.policy = policy

    def forward(self, frames: torch.Tensor, proprio: torch.Tensor) -> torch.Tensor:
        b, t = frames.shape[0], frames.shape[1]
        emb = self.policy.encode(frames.reshape(b * t, *frames.shape[2:]))[0].reshape(b, t, -1)
        emb = self.policy._with_proprio(emb, proprio if self.policy.proprio_dim else None)
        actions = self.policy.head.predict(emb)
        return actions * self.policy.action_std + self.policy.action_mean


def check_exportable(policy: Ch5Policy) -> None:
    head = policy.spec["head"]["type"]
    if head not in DETERMINISTIC_HEADS:
        raise BundleExportError(
            f"{policy.name}: a {head!r} head samples its actions; bundles support the deterministic "
            f"heads {DETERMINISTIC_HEADS} (the runner would not reproduce the sampling)"
        )


def example_inputs(policy: Ch5Policy) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    frames = torch.rand((1, policy.obs_horizon, *policy.image_shape), generator=g)
    proprio = torch.rand((1, policy.obs_horizon, policy.proprio_dim), generator=g)
    return frames, proprio


def export_onnx(graph: Ch5Graph, example, path: str | Path) -> None:
    """The TorchScript-based exporter: one fixed-shape graph, the VQ lookup an ArgMin + Gather."""
    with warnings.catch_warnings():  # the exporter's deprecation notice; shape checks traced as constants
        warnings.simplefilter("ignore")
        torch.onnx.export(
            graph, example, str(path), input_names=["frames", "proprio"], output_names=["actions"],
            opset_version=OPSET, dynamo=False,
        )  # fmt: skip


def export_torchscript(graph: Ch5Graph, example, path: str | Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        traced = torch.jit.trace(graph, example, check_trace=False)
    traced.save(str(path))


class _Recorder:
    """rollout_ch5's policy interface around the eager agent, keeping each observation and command."""

    def __init__(self, agent: AgentPolicy):
        self.agent, self.records = agent, []

    def reset(self) -> None:
        self.agent.reset()
        self._start = True

    def __call__(self, obs: dict) -> np.ndarray:
        action = self.agent(obs)
        self.records.append(({k: np.asarray(obs[k]).copy() for k in OBSERVATION_KEYS}, action, self._start))
        self._start = False
        return action


def record_parity(policy: Ch5Policy, eval_seed: int, episodes: int, seconds: float) -> dict[str, np.ndarray]:
    """The eager policy on the first ``episodes`` evaluation trials for ``seconds`` each: every
    observation it was given and the command it returned (the runner must return the same)."""
    recorder = _Recorder(AgentPolicy(RolloutAgent(policy)))
    for trial in evaluation_trials(eval_seed, episodes):
        rollout_ch5(recorder, trial.mockup_id, trial.rng, seconds, control_hz=EVAL_CONTROL_HZ)
    obs, actions, starts = zip(*recorder.records, strict=True)
    out = {k: np.stack([o[k] for o in obs]) for k in OBSERVATION_KEYS}
    return {**out, "actions": np.stack(actions).astype(np.float32), "episode_start": np.asarray(starts)}


def camera_intrinsics(config: XArmPickConfig) -> dict:
    """Pinhole intrinsics of the simulated eye-in-hand camera (pybullet's FOV is vertical)."""
    cam = config.camera
    fy = IMAGE_HEIGHT / 2.0 / math.tan(math.radians(cam.fov_deg) / 2.0)
    return {
        "width": IMAGE_WIDTH, "height": IMAGE_HEIGHT, "fov_deg_vertical": cam.fov_deg,
        "fx": fy, "fy": fy, "cx": IMAGE_WIDTH / 2.0, "cy": IMAGE_HEIGHT / 2.0, "near_m": cam.near, "far_m": cam.far,
        "mount": {"offset_x_m": cam.offset_x, "offset_z_m": cam.offset_z, "pitch_deg": math.degrees(cam.pitch)},
    }  # fmt: skip


def _evaluation(eval_record: Mapping) -> dict:
    successes = [int(s) for s in eval_record["successes"]]
    low, high = wilson_interval(sum(successes), len(successes))
    return {
        "environment": "simulation (reap.sims.xarm.pick, PyBullet)",
        "success_rate": float(np.mean(successes)) if successes else None,
        "wilson_95": [low, high],
        "trials": len(successes),
        "eval_seed": int(eval_record["eval_seed"]),
        "max_seconds": float(eval_record["max_seconds"]),
        "inference_ms_batch1_eager": eval_record.get("inference_ms_batch1"),
    }


def build_manifest(policy: Ch5Policy, policy_id: str, meta: Mapping, eval_record: Mapping, files: dict) -> dict:
    config = XArmPickConfig()
    chapter, variant, seed = policy_id.split("/")
    action_low = [-config.max_linear_speed] * 3 + [-config.max_yaw_rate, 0.0]
    action_high = [config.max_linear_speed] * 3 + [config.max_yaw_rate, 1.0]
    train_prov, eval_prov = meta.get("provenance") or {}, eval_record.get("provenance") or {}
    return {
        "format": bundle_runner.FORMAT,
        "format_version": bundle_runner.FORMAT_VERSION,
        "policy_id": policy_id,
        "chapter": chapter,
        "variant": variant,
        "seed": int(seed.removeprefix("seed")),
        "provenance": {
            "git_commit": train_prov.get("git_commit"),
            "train": train_prov,
            "evaluation": eval_prov,
        },
        "control_hz": EVAL_CONTROL_HZ,
        "model": {
            "onnx": ONNX_FILE, "torchscript": TORCHSCRIPT_FILE, "opset": OPSET,
            "inputs": {
                "frames": {"shape": [1, policy.obs_horizon, *policy.image_shape], "dtype": "float32",
                           "layout": "N T C H W", "range": [0.0, 1.0]},
                "proprio": {"shape": [1, policy.obs_horizon, policy.proprio_dim], "dtype": "float32",
                            "note": "raw features; standardised inside the graph"},
            },
            "outputs": {"actions": {"shape": [1, policy.action_horizon, policy.action_dim], "dtype": "float32",
                                    "note": "robot units; de-standardised inside the graph"}},
            "standardisation": {
                "proprio_mean": policy.proprio_mean.tolist(), "proprio_std": policy.proprio_std.tolist(),
                "action_mean": policy.action_mean.tolist(), "action_std": policy.action_std.tolist(),
            },
        },
        "observation": {
            "horizon": policy.obs_horizon,
            "history": "the last `horizon` control steps, oldest first; at an episode start the first is repeated",
            "image": {"key": "rgb", "shape": [IMAGE_HEIGHT, IMAGE_WIDTH, 3], "dtype": "uint8", "colour": "RGB",
                      "scaling": "divide by 255", "camera": "eye-in-hand", "intrinsics": camera_intrinsics(config)},
            "proprio": {
                "keys": list(policy.proprio_keys),
                "features": [n for k in policy.proprio_keys for n in FEATURE_NAMES[k]],
                "dim": sum(PROPRIO_FEATURES[k] for k in policy.proprio_keys),
                "from": {"ee_pos": "TCP position (m), z above the table", "ee_yaw": "gripper yaw (rad)",
                         "grip": "pad opening, 1 open .. 0 shut"},
            },
        },
        "action": {
            "names": ACTION_NAMES, "units": ACTION_UNITS,
            "frames": "v_x, v_y in the gripper's own frame (its commanded yaw); v_z vertical; roll and pitch held at 0",
            "low": action_low, "high": action_high, "close_threshold": config.close_threshold,
            "exec_horizon": policy.exec_horizon,
        },
        "evaluation": _evaluation(eval_record),
        "parity": {"file": PARITY_FILE, "tolerance": PARITY_TOLERANCE},
        "files": files,
    }  # fmt: skip


def model_card(manifest: Mapping) -> str:
    ev = manifest["evaluation"]
    rate = "n/a" if ev["success_rate"] is None else f"{ev['success_rate']:.0%}"
    low, high = ev["wilson_95"]
    return f"""# {manifest["policy_id"]}

A reap policy bundle: chapter {manifest["chapter"][2:]}'s {manifest["variant"]}, training seed {manifest["seed"]}.

- **Trained on** demonstrations of the scripted expert in reap's simulated xArm6 picking scene
  (PyBullet); code commit `{manifest["provenance"]["git_commit"]}`, hashes in `manifest.json`.
- **Measured success**: {rate} of {ev["trials"]} simulated trials (Wilson 95%: {low:.0%}–{high:.0%}),
  evaluation seed {ev["eval_seed"]}, {ev["max_seconds"]:g} s per trial.
- **Runs** at {manifest["control_hz"]:g} Hz: `python runner.py .` checks every file's sha256 and replays
  the recorded observations in `parity.npz` (the trained policy's commands, tolerance
  {manifest["parity"]["tolerance"]:g}); `runner.PolicyRunner(".").step(observation)` returns one command,
  and `runner.drive(runner, xarm_driver.XArmDriver.connect(ip, camera, manifest))` runs an
  episode on an xArm6 (`pip install xarm-python-sdk`; mapping in `xarm_driver.py`).
- **Reads** the eye-in-hand RGB image {manifest["observation"]["image"]["shape"]} and
  {", ".join(manifest["observation"]["proprio"]["features"]) or "no proprioception"};
  **returns** {", ".join(manifest["action"]["names"])} ({manifest["action"]["frames"]}).
- **Known limits**: trained and evaluated in simulation only, on the simulator's camera,
  lighting and mock-ups; a real camera, real mushrooms and a real gripper differ. The driver must
  clip commands to the manifest's `action.low`/`action.high` and stop on any robot error.
"""


def _write_bundle_files(policy: Ch5Policy, directory: Path, parity: dict) -> None:
    graph = Ch5Graph(policy).eval()
    example = example_inputs(policy)
    export_onnx(graph, example, directory / ONNX_FILE)
    export_torchscript(graph, example, directory / TORCHSCRIPT_FILE)
    np.savez_compressed(directory / PARITY_FILE, **parity)
    shutil.copyfile(bundle_runner.__file__, directory / RUNNER_FILE)
    shutil.copyfile(xarm_driver.__file__, directory / DRIVER_FILE)


def export_bundle(
    model_path: str | Path,
    eval_json: str | Path,
    out_dir: str | Path,
    policy_id: str,
    *,
    parity_episodes: int = 1,
    parity_seconds: float = 10.0,
) -> dict:
    """Write the bundle of ``model_path`` (with the evaluation it reached, ``eval_json``) to
    ``out_dir``, whole or not at all: the files go to a sibling folder renamed into place."""
    ckpt = load_checkpoint(model_path)
    policy = policy_from_checkpoint(ckpt)
    check_exportable(policy)
    eval_record = json.loads(Path(eval_json).read_text())
    torch.manual_seed(0)
    parity = record_parity(policy, int(eval_record["eval_seed"]), parity_episodes, parity_seconds)
    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", dir=out_dir.parent))
    tmp.chmod(0o755)  # mkdtemp's 0700 would keep the robot's user out
    try:
        _write_bundle_files(policy, tmp, parity)
        hashed = [ONNX_FILE, TORCHSCRIPT_FILE, PARITY_FILE, RUNNER_FILE, DRIVER_FILE]
        files = {name: bundle_runner.sha256_file(tmp / name) for name in hashed}
        manifest = build_manifest(policy, policy_id, ckpt.get("meta") or {}, eval_record, files)
        (tmp / CARD_FILE).write_text(model_card(manifest))
        manifest["files"][CARD_FILE] = bundle_runner.sha256_file(tmp / CARD_FILE)
        (tmp / bundle_runner.MANIFEST).write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
        if out_dir.exists():
            shutil.rmtree(out_dir)
        os.replace(tmp, out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return manifest
