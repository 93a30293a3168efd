"""Export a trained policy as a bundle a robot controller loads without reap or torch.

The network is traced once with everything between the robot's readings and its command
inside the graph: the features' standardisation, the encoder, a VQ codebook (a lookup in
the graph), the head and the actions' de-standardisation.  What the runner does outside the
graph is only what a controller must do anyway: scale the uint8 image to [0, 1], compute
the proprioceptive features, keep the frame history and the queue of planned actions
(``runner.py``, copied into the bundle).  What differs by chapter (the graph, the specs,
the simulated robot) is its adapter (``reap.bundle.adapters``).
"""

from __future__ import annotations

import ctypes
import json
import os
import shutil
import sys
import tempfile
import warnings
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import torch
from torch import nn

from reap.bundle import runner as bundle_runner
from reap.bundle import xarm_driver
from reap.bundle.adapters import Adapter, BundleExportError, adapter_for
from reap.bundle.config import parse_policy_id
from reap.core.stats import wilson_interval

ONNX_FILE, TORCHSCRIPT_FILE, PARITY_FILE, CARD_FILE = "policy.onnx", "policy.ts", "parity.npz", "README.md"
RUNNER_FILE, DRIVER_FILE = "runner.py", "xarm_driver.py"  # robot-side code, copied in
OPSET = 17
PARITY_TOLERANCE = 1e-4  # max abs difference of a deterministic head's commands, robot units

__all__ = ["BundleExportError", "export_bundle", "export_onnx", "export_torchscript", "record_parity"]


def export_onnx(
    graph: nn.Module,
    example: tuple,
    path: str | Path,
    input_names=("frames", "proprio"),
    output_names=("actions",),
    dynamic_axes: dict | None = None,
) -> None:
    """The TorchScript-based exporter: a fixed-shape graph (but ``dynamic_axes``), a VQ lookup
    as ArgMin + Gather."""
    with warnings.catch_warnings():  # the exporter's deprecation notice; shape checks traced as constants
        warnings.simplefilter("ignore")
        torch.onnx.export(
            graph, example, str(path), input_names=list(input_names), output_names=list(output_names),
            opset_version=OPSET, dynamo=False, dynamic_axes=dynamic_axes,
        )  # fmt: skip


def export_torchscript(graph: nn.Module, example: tuple, path: str | Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        traced = torch.jit.trace(graph, example, check_trace=False)
    traced.save(str(path))


class _RecordingController:
    """The trained policy in the runner's place (``runner.drive`` calls ``reset`` and ``step``),
    keeping every reading it is given and every command it returns."""

    def __init__(self, controller, keys, control_hz: float):
        self.controller, self.keys, self.control_hz = controller, list(keys), float(control_hz)
        self.records = {k: [] for k in (*self.keys, "actions", "episode_start")}
        if hasattr(controller, "noise"):
            self.records["noise"] = []

    def reset(self) -> None:
        self.controller.reset()
        self._start = True

    def step(self, obs) -> np.ndarray:
        action = np.asarray(self.controller(obs), np.float32)
        for k in self.keys:
            self.records[k].append(np.asarray(obs[k]).copy())
        self.records["actions"].append(action)
        self.records["episode_start"].append(self._start)
        if "noise" in self.records:
            self.records["noise"].append(np.asarray(self.controller.noise, np.float32).copy())
        self._start = False
        return action


def record_parity(adapter: Adapter, policy, eval_record: Mapping, episodes: int, seconds: float) -> dict:
    """The trained policy on the first ``episodes`` evaluation trials for ``seconds`` each, driven
    by the runner's own loop: every reading it was given and the command it returned (the
    runner must return the same)."""
    spec = adapter.spec(policy)
    recorder = _RecordingController(
        adapter.eager_controller(policy), spec["observation"]["readings"], spec["control_hz"]
    )
    for robot in adapter.robots(eval_record, episodes, max_seconds=seconds):
        bundle_runner.drive(recorder, robot)
    return {k: np.stack(v) if k != "episode_start" else np.asarray(v) for k, v in recorder.records.items()}


def _evaluation(adapter: Adapter, eval_record: Mapping) -> dict:
    successes = [int(s) for s in eval_record["successes"]]
    low, high = wilson_interval(sum(successes), len(successes))
    return {
        **adapter.evaluation(eval_record),
        "success_rate": float(np.mean(successes)) if successes else None,
        "wilson_95": [low, high],
        "trials": len(successes),
    }


def build_manifest(adapter: Adapter, policy, policy_id: str, meta: Mapping, eval_record: Mapping, files: dict) -> dict:
    chapter, variant, seed = parse_policy_id(policy_id)
    spec = adapter.spec(policy)
    train_prov, eval_prov = meta.get("provenance") or {}, eval_record.get("provenance") or {}
    return {
        "format": bundle_runner.FORMAT,
        "format_version": bundle_runner.FORMAT_VERSION,
        "policy_id": policy_id,
        "chapter": chapter,
        "variant": variant,
        "seed": seed,
        "provenance": {"git_commit": train_prov.get("git_commit"), "train": train_prov, "evaluation": eval_prov},
        "control_hz": spec["control_hz"],
        "robot": spec["robot"],
        "model": {
            "onnx": ONNX_FILE,
            "torchscript": TORCHSCRIPT_FILE,
            "opset": OPSET,
            "inputs": spec["inputs"],
            "outputs": spec["outputs"],
            "standardisation": spec["standardisation"],
            **({"sampler": spec["sampler"]} if "sampler" in spec else {}),
        },  # fmt: skip
        **({"controller": spec["controller"]} if "controller" in spec else {}),
        "observation": {
            **spec["observation"],
            "history": "the last `horizon` control steps, oldest first; at an episode start the first is repeated"
            if spec["observation"].get("history_padding", True)
            else "the last `horizon` control steps, oldest first; fewer at an episode start, as they are",
            "scaling": "uint8 image / 255",
        },
        "action": spec["action"],
        "evaluation": _evaluation(adapter, eval_record),
        "parity": {
            "file": PARITY_FILE,
            "tolerance": PARITY_TOLERANCE,
            "keys": spec["observation"]["readings"],
            **({"noise": "each step's plan starts from the recorded noise"} if "sampler" in spec else {}),
        },
        "files": files,
    }


def model_card(manifest: Mapping, trained_on: str) -> str:
    ev, obs = manifest["evaluation"], manifest["observation"]
    rate = "n/a" if ev["success_rate"] is None else f"{ev['success_rate']:.0%}"
    low, high = ev["wilson_95"]
    features = ", ".join(obs["proprio"]["features"]) or "no proprioception"
    driver = (
        "for the xArm6: `xarm_driver.XArmDriver.connect(ip, camera, manifest)`, `pip install xarm-python-sdk`"
        if manifest["chapter"] == "ch5"
        else "no hardware driver ships for this robot yet; reap's README says what one must implement"
    )
    return f"""# {manifest["policy_id"]}

A reap policy bundle: chapter {manifest["chapter"][2:]}'s {manifest["variant"]}, training seed {manifest["seed"]}.

- **Trained on** {trained_on} in reap's simulated scene; code commit
  `{manifest["provenance"]["git_commit"]}`, hashes in `manifest.json`.
- **Measured success**: {rate} of {ev["trials"]} trials in {ev["environment"]} (Wilson 95%:
  {low:.0%}–{high:.0%}), evaluation seed {ev["eval_seed"]}, {ev["max_seconds"]:g} s per trial.
- **Robot**: {manifest["robot"]}.
- **Runs** at {manifest["control_hz"]:g} Hz: `python runner.py .` checks `SHA256SUMS` (the sha256 of every
  file, this card and `manifest.json` included; `sha256sum -c SHA256SUMS` does the same), refuses a
  bundle that fails it, then replays the recorded observations in `parity.npz` (the trained policy's
  commands, tolerance {manifest["parity"]["tolerance"]:g}); `python runner.py . --sha256 DIGEST` also pins
  `SHA256SUMS` itself. `runner.PolicyRunner(".").step(observation)` returns one command
  and `runner.drive(runner, robot)` runs an episode on anything with the `runner.Robot` interface
  ({driver}).
- **Reads** the image `{obs["image"]["key"]}` {obs["image"]["shape"]} uint8 ({obs["image"]["camera"]} camera) and {features};
  **returns** {", ".join(manifest["action"]["names"])} ({manifest["action"]["frames"]}).
- **Known limits**: trained and evaluated in simulation only, on the simulator's camera,
  lighting and objects; a real camera, real mushrooms and a real gripper differ. The runner
  refuses a command that is not finite and clips the others to the manifest's
  `action.low`/`action.high`; a driver must clip them too and stop on any robot error or
  non-finite command.
"""


def _write_bundle_files(adapter: Adapter, policy, directory: Path, parity: dict) -> list[str]:
    """Every file of the bundle but the manifest and the card; returns their names."""
    names = []
    for graph in adapter.graphs(policy):
        onnx_file, ts_file = f"{graph.stem}.onnx", f"{graph.stem}.ts"
        export_onnx(
            graph.module,
            graph.example,
            directory / onnx_file,
            graph.input_names,
            graph.output_names,
            graph.dynamic_axes,
        )
        export_torchscript(graph.module, graph.example, directory / ts_file)
        names += [onnx_file, ts_file]
    np.savez_compressed(directory / PARITY_FILE, **parity)
    shutil.copyfile(bundle_runner.__file__, directory / RUNNER_FILE)
    shutil.copyfile(xarm_driver.__file__, directory / DRIVER_FILE)
    return [*names, PARITY_FILE, RUNNER_FILE, DRIVER_FILE]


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
    ``out_dir``, whole or not at all: every file, the manifest and SHA256SUMS go to a sibling
    folder, which is checked as the runner checks it and only then replaces ``out_dir``
    (``replace_directory``), so an interruption leaves the old bundle or the new one."""
    adapter = adapter_for(parse_policy_id(policy_id)[0])
    policy, meta = adapter.load(model_path)
    eval_record = json.loads(Path(eval_json).read_text())
    adapter.prepare(policy, eval_record)
    adapter.check(policy)
    torch.manual_seed(0)
    parity = record_parity(adapter, policy, eval_record, parity_episodes, parity_seconds)
    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", dir=out_dir.parent))
    tmp.chmod(0o755)  # mkdtemp's 0700 would keep the robot's user out
    try:
        hashed = _write_bundle_files(adapter, policy, tmp, parity)
        files = {name: bundle_runner.sha256_file(tmp / name) for name in hashed}
        manifest = build_manifest(adapter, policy, policy_id, meta, eval_record, files)
        (tmp / CARD_FILE).write_text(model_card(manifest, adapter.trained_on))
        manifest["files"][CARD_FILE] = bundle_runner.sha256_file(tmp / CARD_FILE)
        (tmp / bundle_runner.MANIFEST).write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
        sums = {**manifest["files"], bundle_runner.MANIFEST: bundle_runner.sha256_file(tmp / bundle_runner.MANIFEST)}
        (tmp / bundle_runner.CHECKSUMS).write_text(bundle_runner.checksums_text(sums))
        bundle_runner.verify_bundle(tmp)  # what the runner will check, checked before it replaces anything
        _sync(tmp)
        replace_directory(tmp, out_dir)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)  # the half-written bundle, or the old one swapped out
    return manifest


def _sync(directory: Path) -> None:
    """Every file of ``directory`` and the folder itself on disk, before it is renamed into place."""
    for path in (*sorted(directory.iterdir()), directory):
        try:
            fd = os.open(path, os.O_RDONLY)
        except OSError:  # a folder cannot be opened on Windows
            continue
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _exchange(a: Path, b: Path) -> bool:
    """Swap two folders in one atomic step (Linux's renameat2 with RENAME_EXCHANGE); False where
    this system or file system has no such call (then nothing has moved)."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        renameat2 = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    at_fdcwd, rename_exchange = -100, 2
    return renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0


def replace_directory(new: Path, old: Path) -> None:
    """Put the folder ``new`` at ``old``'s path; the old folder ends at ``new``'s (the caller
    removes it).  At no moment is there no complete folder: where the system can, the two are
    swapped atomically; else the old one is renamed aside, the new one into place, and the old
    one put back if that fails."""
    if not old.exists():
        os.replace(new, old)
        return
    if _exchange(new, old):
        return
    aside = new.with_name(new.name + ".old")
    os.replace(old, aside)
    try:
        os.replace(new, old)
    except BaseException:
        os.replace(aside, old)
        raise
    os.replace(aside, new)
