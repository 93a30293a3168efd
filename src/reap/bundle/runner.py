"""Run an exported reap policy on a robot: numpy and onnxruntime, nothing else.

This file is copied into every bundle as ``runner.py`` and must keep working there on its
own: it imports neither torch nor reap (a test runs it in a fresh interpreter and checks
``sys.modules``).  ``reap-policy BUNDLE`` and ``python runner.py BUNDLE`` are the same.

A bundle is a folder::

    manifest.json   what the network reads and returns, the control rate, the camera,
                    the evaluation it reached and the sha256 of every other file
    policy.onnx     the network: (frames, proprio) -> actions in robot units (chapter 6:
                    the grasp point the servo law acts on; a diffusion policy: the
                    observation features its denoiser is conditioned on)
    denoiser.onnx   a diffusion policy's denoising network (it predicts the noise, the clean
                    chunk or v: the manifest's sampler.prediction), run in the denoising
                    loop here with the scheduler's constants from the manifest
    policy.ts       the same networks as TorchScript, for a controller that runs torch
    parity.npz      observations recorded in simulation with the trained policy's actions
                    (and, for a diffusion policy, the noise each plan started from)
    README.md       the model card
    runner.py       this file
    xarm_driver.py  the xArm6 behind the ``Robot`` interface (xarm-python-sdk)

``PolicyRunner(bundle).step(observation)`` takes one observation at the bundle's control
rate and returns one command.  An observation is a mapping with the robot's raw readings,
as the manifest's ``observation.readings`` names them: the eye-in-hand image (``rgb`` or
``gray``/``depth``, (H, W, C) uint8) and the proprioception the features are computed from
(chapter 5: ``ee_pos`` m, ``ee_yaw`` rad, ``grip`` opening 1 open .. 0 shut; chapter 6:
``z``, the gripper's height in m).  The runner keeps the frame history the network reads
(the first frame repeated at the start of an episode) and the queue of planned actions it
executes before planning again.  A manifest with a ``controller`` (chapter 6's servo law,
Eq. 6.4) has the runner turn the network's output into the command.  Limits are the robot
driver's to enforce (the manifest lists them); the runner returns what the policy commands.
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
FORMAT_VERSION = 2  # 2: a diffusion policy's denoiser output is "prediction" (sampler.prediction says which)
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


def _reading(observation: Mapping, key: str) -> float:
    return float(np.asarray(observation[key], np.float64).reshape(-1)[0])


# feature -> its values from the raw readings; "z" is the robot's own height reading where
# it gives one (the gantry), else the TCP position's third coordinate (the xArm)
FEATURES = {
    "z": lambda o: [_reading(o, "z") if "z" in o else np.asarray(o["ee_pos"], np.float64).reshape(3)[2]],
    "yaw": lambda o: [np.sin(_reading(o, "ee_yaw")), np.cos(_reading(o, "ee_yaw"))],
    "grip": lambda o: [_reading(o, "grip")],
}


def proprio_features(observation: Mapping, keys) -> np.ndarray:
    """(P,) float32 features the network reads: z (m), sin and cos of yaw, gripper opening."""
    unknown = [k for k in keys if k not in FEATURES]
    if unknown:
        raise BundleError(f"the manifest asks for proprioceptive inputs {unknown} this runner does not know")
    return np.asarray([v for k in keys for v in FEATURES[k](observation)], np.float32)


def servo_command(target: np.ndarray, controller: Mapping) -> np.ndarray:
    """Chapter 6's Eq. 6.4 on a grasp point ``target`` (gripper frame, m): (v_x, v_y, v_z,
    servo_done), v = k_p target until |target| < delta, saturated as a whole at max_speed."""
    g = np.asarray(target, np.float64).reshape(3)
    if np.linalg.norm(g) < float(controller["delta_m"]):
        return np.asarray([0.0, 0.0, 0.0, 1.0], np.float32)
    velocity = float(controller["k_p"]) * g
    peak, limit = float(np.max(np.abs(velocity))), float(controller["max_speed_m_s"])
    if peak > limit:
        velocity *= limit / peak
    return np.asarray([*velocity, 0.0], np.float32)


def run_denoiser(session, x: np.ndarray, t: int, cond: np.ndarray) -> np.ndarray:
    """One call of an exported denoiser (an onnxruntime session): its prediction for ``x`` at ``t``
    (its one output: "prediction", or "eps" in a format-1 bundle, which always predicted the noise)."""
    return session.run(None, {"sample": x, "timestep": np.asarray([t], np.int64), "cond": cond})[0]


PREDICTIONS = ("epsilon", "sample", "v_prediction")


def clean_and_noise(prediction: str, out: np.ndarray, x: np.ndarray, a_t: np.float32):
    """(x0, epsilon) from the denoiser's output ``out`` for chunk ``x`` at cumulative alpha ``a_t``,
    for each of diffusers' prediction types (DDIMScheduler.step, step 3)."""
    one = np.float32(1)
    if prediction == "epsilon":
        return (x - (one - a_t) ** np.float32(0.5) * out) / a_t ** np.float32(0.5), out
    if prediction == "sample":
        return out, (x - a_t ** np.float32(0.5) * out) / (one - a_t) ** np.float32(0.5)
    if prediction == "v_prediction":
        return (
            a_t ** np.float32(0.5) * x - (one - a_t) ** np.float32(0.5) * out,
            a_t ** np.float32(0.5) * out + (one - a_t) ** np.float32(0.5) * x,
        )
    raise BundleError(f"the manifest's sampler predicts {prediction!r}; this runner knows {PREDICTIONS}")


def ddim_sample(denoise, cond: np.ndarray, noise: np.ndarray, sampler: Mapping) -> np.ndarray:
    """The deterministic DDIM reverse process (eta 0) from ``noise``: ``denoise(x, t, cond)`` is the
    network, predicting what the manifest's ``sampler.prediction`` names; ``sampler`` gives every
    step's timestep and cumulative alphas (diffusers' DDIMScheduler, in float32 as it computes).
    x0 is clipped to the sampler's range before the step, epsilon is not re-derived (as diffusers)."""
    x = np.asarray(noise, np.float32)
    clip = sampler.get("clip_sample_range")
    prediction = sampler.get("prediction", "epsilon")
    for t, a_t, a_prev in zip(sampler["timesteps"], sampler["alpha_prod_t"], sampler["alpha_prod_prev"], strict=True):
        a_t, a_prev = np.float32(a_t), np.float32(a_prev)
        x0, eps = clean_and_noise(prediction, denoise(x, int(t), cond), x, a_t)
        if clip is not None:
            x0 = np.clip(x0, -np.float32(clip), np.float32(clip))
        x = a_prev ** np.float32(0.5) * x0 + (np.float32(1) - a_prev) ** np.float32(0.5) * eps
    return x


class PolicyRunner:
    """One bundle's policy at batch 1 on the CPU; ``step`` is what a robot controller calls."""

    def __init__(self, directory: str | Path, threads: int = 1):
        import onnxruntime as ort

        self.directory = Path(directory)
        self.manifest = verify_bundle(self.directory)
        options = ort.SessionOptions()
        options.intra_op_num_threads = int(threads)
        options.inter_op_num_threads = 1
        model = self.manifest["model"]

        def session(name):
            return ort.InferenceSession(str(self.directory / name), options, providers=["CPUExecutionProvider"])

        self.session = session(model["onnx"])
        self.output_name = next(iter(model["outputs"]))
        self.sampler = model.get("sampler")  # a diffusion policy's denoising loop
        self.denoiser = session(self.sampler["denoiser_onnx"]) if self.sampler else None
        self.controller = self.manifest.get("controller")
        obs, act = self.manifest["observation"], self.manifest["action"]
        self.image_key = obs["image"]["key"]
        self.image_shape = tuple(int(v) for v in obs["image"]["shape"])  # (H, W, C)
        self.proprio_keys = list(obs["proprio"]["keys"])
        self.uses_proprio = "proprio" in self.manifest["model"]["inputs"]
        self.obs_horizon = int(obs["horizon"])
        self.pad_history = bool(obs.get("history_padding", True))  # BeT reads a short history as it is
        self.exec_horizon = int(act["exec_horizon"])
        self.reset()

    @property
    def control_hz(self) -> float:
        return float(self.manifest["control_hz"])

    def reset(self) -> None:
        """Start an episode: no history, nothing planned (and the sampler's noise restarted)."""
        self.frames: deque = deque(maxlen=self.obs_horizon)
        self.proprio: deque = deque(maxlen=self.obs_horizon)
        self.queue: deque = deque()
        self.rng = np.random.default_rng(int(self.sampler["seed"])) if self.sampler else None

    def _image(self, observation: Mapping) -> np.ndarray:
        image = np.asarray(observation[self.image_key])
        if image.shape != self.image_shape or image.dtype != np.uint8:
            raise ValueError(
                f"expected a {self.image_key} image {self.image_shape} uint8, got {image.shape} {image.dtype}"
            )
        return image

    def network(self, inputs: dict) -> np.ndarray:
        """The policy graph on {"frames", "proprio"} batches: its one output."""
        return self.session.run([self.output_name], inputs)[0]

    def denoise(self, x: np.ndarray, t: int, cond: np.ndarray) -> np.ndarray:
        """The diffusion policy's denoiser output for chunk ``x`` at timestep ``t``."""
        return run_denoiser(self.denoiser, x, t, cond)

    def noise(self) -> np.ndarray:
        """The standard normal chunk a plan starts from, drawn from the runner's own generator."""
        return self.rng.standard_normal((1, *self.sampler["chunk_shape"])).astype(np.float32)

    def plan(self, frames: np.ndarray, proprio: np.ndarray, noise: np.ndarray | None = None) -> np.ndarray:
        """(exec_horizon, A) network outputs from (T, H, W, C) uint8 frames and (T, P) features;
        a diffusion policy denoises ``noise`` (else a fresh draw) into its chunk."""
        x = frames.astype(np.float32).transpose(0, 3, 1, 2)[None] / np.float32(255.0)
        inputs = {"frames": x}
        if self.uses_proprio:
            inputs["proprio"] = proprio.astype(np.float32)[None]
        out = self.network(inputs)
        if self.sampler:
            noise = (
                self.noise()
                if noise is None
                else np.asarray(noise, np.float32).reshape(1, *self.sampler["chunk_shape"])
            )
            chunk = ddim_sample(self.denoise, out, noise, self.sampler)[0]
            std = np.asarray(self.manifest["model"]["standardisation"]["action_std"], np.float32)
            mean = np.asarray(self.manifest["model"]["standardisation"]["action_mean"], np.float32)
            start = int(self.sampler["exec_start"])
            return chunk[start : start + self.exec_horizon] * std + mean
        return out[0, : self.exec_horizon]

    def step(self, observation: Mapping, noise: np.ndarray | None = None) -> np.ndarray:
        """One command (A,) for this control step (``noise``: the chunk a plan made now starts from)."""
        self.frames.append(self._image(observation))
        self.proprio.append(proprio_features(observation, self.proprio_keys))
        if not self.queue:
            frames, proprio = list(self.frames), list(self.proprio)
            missing = self.obs_horizon - len(frames) if self.pad_history else 0  # episode start: repeat the first
            frames, proprio = [frames[0]] * missing + frames, [proprio[0]] * missing + proprio
            self.queue.extend(self.plan(np.stack(frames), np.stack(proprio), noise))
        output = self.queue.popleft()
        if self.controller:
            return servo_command(output, self.controller)
        return np.asarray(output, np.float32)

    __call__ = step


class Robot(Protocol):
    """What the runner drives: the simulated robots (``reap.bundle.sim_robot``: the xArm, the
    Panda hand, the gantry) and the real xArm (``xarm_driver.XArmDriver``) implement it, so a
    bundle is checked in simulation through exactly the loop a robot runs."""

    done: bool  # the robot side ended the episode (the simulation's success or time limit)

    def observe(self) -> Mapping:
        """The raw readings the manifest's ``observation.readings`` names (e.g. rgb, ee_pos, ee_yaw, grip)."""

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
    if runner.sampler and "noise" not in record:
        raise BundleError(f"{directory}: a sampling policy's parity record without the noise its plans started from")
    errors = []
    for i in range(len(record["actions"])):
        if record["episode_start"][i]:
            runner.reset()
        observation = {k: record[k][i] for k in runner.manifest["parity"]["keys"]}
        noise = record["noise"][i] if "noise" in record else None
        errors.append(np.abs(runner.step(observation, noise) - record["actions"][i]).max())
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
