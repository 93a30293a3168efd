"""Run an exported reap policy on a robot: numpy and onnxruntime, nothing else.

This file is copied into every bundle as ``runner.py`` and must keep working there on its
own: it imports neither torch nor reap (a test runs it in a fresh interpreter and checks
``sys.modules``).  ``reap-policy BUNDLE`` and ``python runner.py BUNDLE`` are the same.

A bundle is a folder::

    manifest.json   what the network reads and returns, the control rate, the camera,
                    the evaluation it reached and the sha256 of every other file
    policy.onnx     the network: (frames, proprio) -> actions in robot units
    policy.ts       the same network as TorchScript, for a controller that runs torch
    parity.npz      observations recorded in simulation with the trained policy's actions
    README.md       the model card
    runner.py       this file
    xarm_driver.py  the xArm6 behind the ``Robot`` interface (xarm-python-sdk)

``PolicyRunner(bundle).step(observation)`` takes one observation at the bundle's control
rate and returns one command.  An observation is a mapping with the robot's raw readings,
as the manifest's ``observation.readings`` names them: the eye-in-hand image (``rgb`` or
``gray``/``depth``, (H, W, C) uint8) and the proprioception the features are computed from
(chapter 5: ``ee_pos`` m, ``ee_yaw`` rad, ``grip`` opening 1 open .. 0 shut).  The runner keeps the frame history the
network reads (the first frame repeated at the start of an episode) and the queue of
planned actions it executes before planning again.  Limits are the robot driver's to
enforce (the manifest lists them); the runner returns what the policy commands.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from collections import deque
from collections.abc import Mapping
from pathlib import Path
from typing import Protocol

import numpy as np

FORMAT = "reap-policy-bundle"
FORMAT_VERSION = 1
MANIFEST = "manifest.json"


class BundleError(RuntimeError):
    """A bundle that must not be run: missing, tampered with, or of an unknown format."""


def sha256_file(path: str | Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def verify_bundle(directory: str | Path) -> dict:
    """The manifest, once every file it lists has the sha256 it records; else a BundleError naming the file."""
    directory = Path(directory)
    path = directory / MANIFEST
    if not path.is_file():
        raise BundleError(f"{path}: no manifest; not a policy bundle")
    try:
        manifest = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise BundleError(f"{path}: not valid JSON ({err})") from err
    if manifest.get("format") != FORMAT or int(manifest.get("format_version", -1)) > FORMAT_VERSION:
        raise BundleError(
            f"{path}: format {manifest.get('format')!r} v{manifest.get('format_version')}; "
            f"this runner reads {FORMAT} up to v{FORMAT_VERSION}"
        )
    for name, expected in sorted(manifest.get("files", {}).items()):
        file = directory / name
        if not file.is_file():
            raise BundleError(f"{file}: listed in the manifest but missing")
        actual = sha256_file(file)
        if actual != expected:
            raise BundleError(f"{file}: sha256 {actual} does not match the manifest's {expected}")
    return manifest


def proprio_features(observation: Mapping, keys) -> np.ndarray:
    """(P,) float32 features the network reads: z (m), sin and cos of yaw, gripper opening."""
    if not keys:
        return np.zeros(0, np.float32)
    pos = np.asarray(observation["ee_pos"], np.float64).reshape(3)
    yaw = float(np.asarray(observation["ee_yaw"], np.float64).reshape(-1)[0])
    grip = float(np.asarray(observation["grip"], np.float64).reshape(-1)[0])
    parts = {"z": [pos[2]], "yaw": [np.sin(yaw), np.cos(yaw)], "grip": [grip]}
    unknown = [k for k in keys if k not in parts]
    if unknown:
        raise BundleError(f"the manifest asks for proprioceptive inputs {unknown} this runner does not know")
    return np.asarray([v for k in keys for v in parts[k]], np.float32)


class PolicyRunner:
    """One bundle's policy at batch 1 on the CPU; ``step`` is what a robot controller calls."""

    def __init__(self, directory: str | Path, threads: int = 1):
        import onnxruntime as ort

        self.directory = Path(directory)
        self.manifest = verify_bundle(self.directory)
        options = ort.SessionOptions()
        options.intra_op_num_threads = int(threads)
        options.inter_op_num_threads = 1
        onnx_file = self.directory / self.manifest["model"]["onnx"]
        self.session = ort.InferenceSession(str(onnx_file), options, providers=["CPUExecutionProvider"])
        obs, act = self.manifest["observation"], self.manifest["action"]
        self.image_key = obs["image"]["key"]
        self.image_shape = tuple(int(v) for v in obs["image"]["shape"])  # (H, W, C)
        self.proprio_keys = list(obs["proprio"]["keys"])
        self.uses_proprio = "proprio" in self.manifest["model"]["inputs"]
        self.obs_horizon = int(obs["horizon"])
        self.exec_horizon = int(act["exec_horizon"])
        self.reset()

    @property
    def control_hz(self) -> float:
        return float(self.manifest["control_hz"])

    def reset(self) -> None:
        """Start an episode: no history, nothing planned."""
        self.frames: deque = deque(maxlen=self.obs_horizon)
        self.proprio: deque = deque(maxlen=self.obs_horizon)
        self.queue: deque = deque()

    def _image(self, observation: Mapping) -> np.ndarray:
        image = np.asarray(observation[self.image_key])
        if image.shape != self.image_shape or image.dtype != np.uint8:
            raise ValueError(
                f"expected a {self.image_key} image {self.image_shape} uint8, got {image.shape} {image.dtype}"
            )
        return image

    def plan(self, frames: np.ndarray, proprio: np.ndarray) -> np.ndarray:
        """(exec_horizon, A) commands from (T, H, W, C) uint8 frames and (T, P) features."""
        x = frames.astype(np.float32).transpose(0, 3, 1, 2)[None] / np.float32(255.0)
        inputs = {"frames": x}
        if self.uses_proprio:
            inputs["proprio"] = proprio.astype(np.float32)[None]
        (actions,) = self.session.run(["actions"], inputs)
        return actions[0, : self.exec_horizon]

    def step(self, observation: Mapping) -> np.ndarray:
        """One command (A,) for this control step."""
        self.frames.append(self._image(observation))
        self.proprio.append(proprio_features(observation, self.proprio_keys))
        if not self.queue:
            frames, proprio = list(self.frames), list(self.proprio)
            missing = self.obs_horizon - len(frames)  # episode start: repeat the first frame
            frames, proprio = [frames[0]] * missing + frames, [proprio[0]] * missing + proprio
            self.queue.extend(self.plan(np.stack(frames), np.stack(proprio)))
        return np.asarray(self.queue.popleft(), np.float32)

    __call__ = step


class Robot(Protocol):
    """What the runner drives: the simulated xArm (``reap.bundle.sim_robot``) and the real one
    (``xarm_driver.XArmDriver``) both implement it, so a bundle is checked in simulation
    through exactly the loop a robot runs."""

    done: bool  # the robot side ended the episode (the simulation's success or time limit)

    def observe(self) -> Mapping:
        """The raw readings the manifest's observation names: rgb, ee_pos, ee_yaw, grip."""

    def send(self, command: np.ndarray) -> None:
        """One command in the manifest's action units, held until the next."""

    def stop(self) -> None:
        """Bring the robot to rest (always called when driving ends, however it ends)."""


def drive(runner: PolicyRunner, robot: Robot, max_steps: int | None = None, *, realtime: bool = False) -> int:
    """Run one episode: observe, step, send at the bundle's control rate until the robot is
    done or ``max_steps``; ``realtime`` sleeps out each control period (a real robot).
    Returns the control steps taken."""
    runner.reset()
    period, steps = 1.0 / runner.control_hz, 0
    try:
        while not robot.done and (max_steps is None or steps < max_steps):
            started = time.monotonic()
            robot.send(runner.step(robot.observe()))
            steps += 1
            if realtime:
                time.sleep(max(0.0, period - (time.monotonic() - started)))
    finally:
        robot.stop()
    return steps


def replay_parity(directory: str | Path, threads: int = 1, runner: PolicyRunner | None = None) -> dict:
    """Run the bundle's recorded observations through a fresh runner (``runner``, else one on the
    ONNX graph), episode by episode, and compare its commands with the trained policy's: the
    maximum absolute difference."""
    runner = runner or PolicyRunner(directory, threads)
    with np.load(Path(directory) / runner.manifest["parity"]["file"]) as data:
        record = {k: data[k] for k in data.files}
    errors = []
    for i in range(len(record["actions"])):
        if record["episode_start"][i]:
            runner.reset()
        observation = {k: record[k][i] for k in runner.manifest["parity"]["keys"]}
        errors.append(np.abs(runner.step(observation) - record["actions"][i]).max())
    return {"observations": len(errors), "max_abs_error": float(np.max(errors))}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="reap-policy", description=__doc__.split("\n\n")[0])
    parser.add_argument("bundle", help="a bundle folder (manifest.json, policy.onnx, ...)")
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args(argv)
    try:
        manifest = verify_bundle(args.bundle)
        parity = replay_parity(args.bundle, args.threads)
    except BundleError as err:
        print(f"reap-policy: {err}", file=sys.stderr)
        return 2
    tolerance = float(manifest["parity"]["tolerance"])
    report = {"policy": manifest["policy_id"], **parity, "tolerance": tolerance}
    print(json.dumps(report, indent=2))
    return 0 if parity["max_abs_error"] <= tolerance else 1


if __name__ == "__main__":
    sys.exit(main())
