"""Run an exported reap policy on a robot: numpy and onnxruntime, nothing else.

This file is copied into every bundle as ``runner.py`` and must keep working there on its
own: it imports neither torch nor reap (a test runs it in a fresh interpreter and checks
``sys.modules``).  ``reap-policy BUNDLE`` and ``python runner.py BUNDLE`` are the same.

A bundle is a folder::

    SHA256SUMS      the sha256 of every other file, the manifest's included, in
                    ``sha256sum`` format (``sha256sum -c SHA256SUMS`` checks it too)
    manifest.json   what the network reads and returns, the control rate, the camera,
                    the limits of a command, the evaluation it reached and (``files``) the
                    sha256 of every file but itself and SHA256SUMS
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

Before it reads anything else the runner checks SHA256SUMS: every file it lists must be a
plain file of the bundle's own folder (a bare name: no ``..``, no folder, not absolute,
not a symbolic link) with the listed sha256, and the manifest must be one of them.  Only
then is the manifest read; it must hold every key the runner uses, of the right type, its
``files`` must be what SHA256SUMS lists, and every file it names (the graphs, the parity
record) must be listed.  Anything else raises ``BundleError`` naming the file or the key
(``reap-policy`` exits with ``EXIT_REFUSED``, 3; a parity failure exits with 1).  A file is
loaded from the bytes whose sha256 was checked as they were read.  SHA256SUMS guards
against a file changed, swapped or added on its own; whoever can rewrite every file can
rewrite SHA256SUMS too, which is what ``expected_sha256`` (``--sha256``: the sha256 of
SHA256SUMS itself, ``bundle_digest``, recorded by ``reap bundle-verify``) pins.  Bundles of
format 2 and earlier have no SHA256SUMS and are refused: export them again.

``PolicyRunner(bundle).step(observation)`` takes one observation at the bundle's control
rate and returns one command.  An observation is a mapping with the robot's raw readings,
as the manifest's ``observation.readings`` names them: the eye-in-hand image (``rgb`` or
``gray``/``depth``, (H, W, C) uint8) and the proprioception the features are computed from
(chapter 5: ``ee_pos`` m, ``ee_yaw`` rad, ``grip`` opening 1 open .. 0 shut; chapter 6:
``z``, the gripper's height in m).  The runner keeps the frame history the network reads
(the first frame repeated at the start of an episode) and the queue of planned actions it
executes before planning again.  A manifest with a ``controller`` (chapter 6's servo law,
Eq. 6.4) has the runner turn the network's output into the command.  No command leaves
``step`` unchecked: one that is not the manifest's action size or not finite raises
``CommandError`` (``drive`` then stops the robot), and a finite one is clipped to the
manifest's ``action.low`` / ``action.high``, as the simulators and the driver clip it.
``policy_command`` is the policy's command before that check (what parity compares).
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import math
import re
import sys
import time
from collections import deque
from collections.abc import Mapping
from pathlib import Path
from typing import Protocol

import numpy as np

FORMAT = "reap-policy-bundle"
# 3: SHA256SUMS covers every file, the manifest included, and the manifest is checked key by key;
# 2: a diffusion policy's denoiser output is "prediction" (sampler.prediction says which)
FORMAT_VERSION = 3
MANIFEST, CHECKSUMS = "manifest.json", "SHA256SUMS"
EXIT_PARITY, EXIT_REFUSED = 1, 3  # reap-policy's exit codes (argparse's usage error is 2)


class BundleError(RuntimeError):
    """A bundle that must not be run: missing, tampered with, malformed, or of an unknown format."""


class CommandError(RuntimeError):
    """A command the runner will not return: not the manifest's action size, or not finite."""


def sha256_file(path: str | Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9._-]*")  # a bare file name: no folder, no "..", nothing hidden
_LINE = re.compile(r"([0-9a-f]{64}) [ *](.+)")  # sha256sum's text and binary modes


def checksums_text(files: Mapping[str, str]) -> str:
    """SHA256SUMS for ``files`` (name -> sha256), sorted, in ``sha256sum`` format."""
    return "".join(f"{digest}  {name}\n" for name, digest in sorted(files.items()))


def bundle_digest(directory: str | Path) -> str:
    """The sha256 of the bundle's SHA256SUMS: one value that pins every file of the bundle."""
    return sha256_file(Path(directory) / CHECKSUMS)


def _member(directory: Path, name, where: str) -> Path:
    """The path of the bundle's own file ``name`` (a plain file in its folder, not a link), or a BundleError."""
    if not isinstance(name, str) or not _NAME.fullmatch(name) or name == CHECKSUMS:
        raise BundleError(f"{where}: {name!r} is not a file of the bundle (a bare name inside its folder)")
    path = directory / name
    if path.is_symlink():
        raise BundleError(f"{path}: a symbolic link; a bundle holds its own files")
    if not path.is_file():
        raise BundleError(f"{path}: listed in {CHECKSUMS} but missing")
    if path.resolve().parent != directory.resolve():
        raise BundleError(f"{path}: resolves outside the bundle")
    return path


def _parse_checksums(directory: Path, data: bytes) -> dict:
    path = directory / CHECKSUMS
    try:
        lines = data.decode("utf-8").splitlines()
    except UnicodeDecodeError as err:
        raise BundleError(f"{path}: not text ({err})") from err
    sums: dict = {}
    for number, line in enumerate(lines, 1):
        match = _LINE.fullmatch(line)
        if not match:
            raise BundleError(f"{path}, line {number}: not '<sha256>  <file>'")
        digest, name = match.groups()
        _member(directory, name, f"{path}, line {number}")
        if name in sums:
            raise BundleError(f"{path}: {name} is listed twice")
        sums[name] = digest
    if MANIFEST not in sums:
        raise BundleError(f"{path}: does not list {MANIFEST}")
    return sums


_REQUIRED = object()  # manifest_value's "no default": the key must be there


def _kind_error(key: str, value, wanted: str) -> BundleError:
    return BundleError(f"{MANIFEST}: key {key!r} must be {wanted}, not {value!r}")


def _is_number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


# what the manifest's values must be: a predicate and its description
KINDS = {
    "text": (lambda v: isinstance(v, str) and v != "", "a non-empty string"),
    "name": (lambda v: isinstance(v, str) and bool(_NAME.fullmatch(v)), "a file name inside the bundle"),
    "mapping": (lambda v: isinstance(v, Mapping), "an object"),
    "bool": (lambda v: isinstance(v, bool), "true or false"),
    "int": (_is_int, "an integer"),
    "count": (lambda v: _is_int(v) and v >= 0, "an integer >= 0"),
    "positive": (lambda v: _is_int(v) and v > 0, "an integer > 0"),
    "number": (_is_number, "a finite number"),
    "rate": (lambda v: _is_number(v) and v > 0, "a finite number > 0"),
    "numbers": (lambda v: isinstance(v, list) and len(v) > 0 and all(map(_is_number, v)), "a list of finite numbers"),
    "ints": (lambda v: isinstance(v, list) and len(v) > 0 and all(map(_is_int, v)), "a list of integers"),
    "texts": (lambda v: isinstance(v, list) and all(isinstance(s, str) and s for s in v), "a list of strings"),
    "shape": (lambda v: isinstance(v, list) and len(v) > 0 and all(_is_int(s) and s > 0 for s in v),
              "a list of integers > 0"),
    "sha256s": (lambda v: isinstance(v, Mapping) and all(isinstance(d, str) and re.fullmatch("[0-9a-f]{64}", d)
                                                         for d in v.values()), "an object of sha256 digests"),
    "range": (lambda v: v is None or _is_number(v) and v > 0, "null or a finite number > 0"),
}  # fmt: skip


def manifest_value(manifest: Mapping, key: str, kind: str, default=_REQUIRED):
    """``manifest``'s value at the dotted ``key``, checked to be of ``kind`` (``KINDS``); a
    BundleError naming the key if it is missing (and has no ``default``) or of another kind."""
    node, parts = manifest, key.split(".")
    for depth, part in enumerate(parts):
        if not isinstance(node, Mapping):
            raise _kind_error(".".join(parts[:depth]), node, KINDS["mapping"][1])
        if part not in node:
            if default is not _REQUIRED:
                return default
            raise BundleError(f"{MANIFEST}: key {'.'.join(parts[: depth + 1])!r} is missing")
        node = node[part]
    ok, wanted = KINDS[kind]
    if not ok(node):
        raise _kind_error(key, node, wanted)
    return node


REQUIRED = {
    "policy_id": "text", "chapter": "text", "control_hz": "rate",
    "model.onnx": "name", "model.torchscript": "name", "model.inputs": "mapping", "model.outputs": "mapping",
    "model.standardisation": "mapping",
    "observation.horizon": "positive", "observation.readings": "texts",
    "observation.image.key": "text", "observation.image.shape": "shape",
    "observation.proprio.keys": "texts", "observation.proprio.features": "texts",
    "action.names": "texts", "action.low": "numbers", "action.high": "numbers",
    "action.close_threshold": "number", "action.exec_horizon": "positive",
    "parity.file": "name", "parity.tolerance": "number", "parity.keys": "texts",
    "files": "sha256s",
}  # fmt: skip
OPTIONAL = {"observation.history_padding": "bool", "controller": "mapping", "model.sampler": "mapping"}
CONTROLLER = {"controller.k_p": "number", "controller.delta_m": "number", "controller.max_speed_m_s": "rate"}
SAMPLER = {
    "model.sampler.denoiser_onnx": "name", "model.sampler.denoiser_torchscript": "name",
    "model.sampler.seed": "count", "model.sampler.chunk_shape": "shape", "model.sampler.exec_start": "count",
    "model.sampler.timesteps": "ints", "model.sampler.alpha_prod_t": "numbers",
    "model.sampler.alpha_prod_prev": "numbers",
    "model.standardisation.action_mean": "numbers", "model.standardisation.action_std": "numbers",
}  # fmt: skip


def check_manifest(manifest) -> None:
    """Every key the runner reads, there and of the right kind; else a BundleError naming it."""
    if not isinstance(manifest, Mapping):
        raise BundleError(f"{MANIFEST}: not a JSON object")
    for key, kind in REQUIRED.items():
        manifest_value(manifest, key, kind)
    for key, kind in OPTIONAL.items():
        manifest_value(manifest, key, kind, None)
    if "controller" in manifest:
        for key, kind in CONTROLLER.items():
            manifest_value(manifest, key, kind)
    if "sampler" in manifest["model"]:
        for key, kind in SAMPLER.items():
            manifest_value(manifest, key, kind)
        manifest_value(manifest, "model.sampler.clip_sample_range", "range", None)
        prediction = manifest_value(manifest, "model.sampler.prediction", "text", "epsilon")
        if prediction not in PREDICTIONS:
            raise _kind_error("model.sampler.prediction", prediction, f"one of {PREDICTIONS}")
    if not manifest["model"]["outputs"]:
        raise _kind_error("model.outputs", {}, "an object naming the network's output")
    action = manifest["action"]
    if not len(action["names"]) == len(action["low"]) == len(action["high"]):
        raise BundleError(f"{MANIFEST}: action.names, action.low and action.high differ in length")
    if any(lo > hi for lo, hi in zip(action["low"], action["high"], strict=True)):
        raise BundleError(f"{MANIFEST}: action.low is above action.high")
    if len(manifest["observation"]["image"]["shape"]) != 3:
        raise _kind_error("observation.image.shape", manifest["observation"]["image"]["shape"], "(H, W, C)")
    unknown = [k for k in manifest["observation"]["proprio"]["keys"] if k not in FEATURES]
    if unknown:
        raise BundleError(f"{MANIFEST}: observation.proprio.keys asks for {unknown}, which this runner does not know")
    if "sampler" in manifest["model"]:
        sampler = manifest["model"]["sampler"]
        steps = {len(sampler[k]) for k in ("timesteps", "alpha_prod_t", "alpha_prod_prev")}
        if len(steps) != 1:
            raise BundleError(f"{MANIFEST}: model.sampler's timesteps and alphas differ in length")
        if len(sampler["chunk_shape"]) != 2:
            raise _kind_error("model.sampler.chunk_shape", sampler["chunk_shape"], "[steps, action size]")


def named_files(manifest: Mapping) -> dict:
    """The files the manifest has the runner load: key -> file name."""
    names = {"model.onnx": manifest["model"]["onnx"], "model.torchscript": manifest["model"]["torchscript"],
             "parity.file": manifest["parity"]["file"]}  # fmt: skip
    sampler = manifest["model"].get("sampler")
    if sampler:
        names["model.sampler.denoiser_onnx"] = sampler["denoiser_onnx"]
        names["model.sampler.denoiser_torchscript"] = sampler["denoiser_torchscript"]
    return names


class Bundle:
    """A checked bundle: its folder, its SHA256SUMS (``files``: name -> sha256), the digest of
    SHA256SUMS and the manifest.  ``read`` gives a listed file's bytes, checked as they are read."""

    def __init__(self, directory: str | Path, expected_sha256: str | None = None):
        self.directory = directory = Path(directory)
        if not directory.is_dir():
            raise BundleError(f"{directory}: not a folder; not a policy bundle")
        sums_path = directory / CHECKSUMS
        if sums_path.is_symlink() or not sums_path.is_file():
            raise BundleError(
                f"{sums_path}: missing; not a policy bundle of format {FORMAT_VERSION} (bundles of format 2 and "
                f"earlier leave their manifest unhashed and are refused: export them again)"
            )
        data = sums_path.read_bytes()
        self.digest = hashlib.sha256(data).hexdigest()
        if expected_sha256 is not None and self.digest != expected_sha256.strip().lower():
            raise BundleError(f"{sums_path}: sha256 {self.digest} is not the expected {expected_sha256}")
        self.files = _parse_checksums(directory, data)
        for name in sorted(self.files):
            if name != MANIFEST:
                self._check(name, sha256_file(directory / name))
        try:
            self.manifest = json.loads(self.read(MANIFEST))
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            raise BundleError(f"{directory / MANIFEST}: not valid JSON ({err})") from err
        self._check_manifest()

    def _check(self, name: str, actual: str) -> None:
        expected = self.files[name]
        if actual != expected:
            raise BundleError(f"{self.directory / name}: sha256 {actual} does not match {CHECKSUMS}'s {expected}")

    def _check_manifest(self) -> None:
        manifest, path = self.manifest, self.directory / MANIFEST
        if not isinstance(manifest, Mapping):
            raise BundleError(f"{path}: not a JSON object")
        fmt, version = manifest.get("format"), manifest.get("format_version")
        if fmt != FORMAT or not _is_int(version) or version != FORMAT_VERSION:
            raise BundleError(
                f"{path}: format {fmt!r} v{version}; this runner reads {FORMAT} v{FORMAT_VERSION}"
                + (" (export it again)" if fmt == FORMAT and _is_int(version) and version < FORMAT_VERSION else "")
            )
        check_manifest(manifest)
        listed = {name: d for name, d in self.files.items() if name != MANIFEST}
        if dict(manifest["files"]) != listed:
            differ = sorted(set(manifest["files"]).symmetric_difference(listed)) or sorted(
                n for n in listed if manifest["files"][n] != listed[n]
            )
            raise BundleError(f"{path}: its files do not match {CHECKSUMS} ({', '.join(differ)})")
        for key, name in named_files(manifest).items():
            if name not in listed:
                raise BundleError(f"{path}: {key} names {name!r}, which {CHECKSUMS} does not list")

    def read(self, name: str) -> bytes:
        """The bytes of the listed file ``name``, with the sha256 SHA256SUMS lists; else a BundleError."""
        if name not in self.files:
            raise BundleError(f"{self.directory}: {name!r} is not listed in {CHECKSUMS}")
        data = _member(self.directory, name, str(self.directory / CHECKSUMS)).read_bytes()
        self._check(name, hashlib.sha256(data).hexdigest())
        return data


def verify_bundle(directory: str | Path, expected_sha256: str | None = None) -> dict:
    """The manifest, once SHA256SUMS (and ``expected_sha256``, its own sha256, if given) holds for
    every file and the manifest has every key the runner reads; else a BundleError naming the
    file or the key."""
    return Bundle(directory, expected_sha256).manifest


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

    def __init__(self, directory: str | Path, threads: int = 1, expected_sha256: str | None = None):
        import onnxruntime as ort

        self.directory = Path(directory)
        self.bundle = Bundle(self.directory, expected_sha256)  # checked before anything is loaded
        self.manifest = self.bundle.manifest
        options = ort.SessionOptions()
        options.intra_op_num_threads = int(threads)
        options.inter_op_num_threads = 1
        model = self.manifest["model"]

        def session(name):  # from the bytes whose sha256 was checked
            return ort.InferenceSession(self.bundle.read(name), options, providers=["CPUExecutionProvider"])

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
        self.action_names = list(act["names"])
        self.low, self.high = np.asarray(act["low"], np.float32), np.asarray(act["high"], np.float32)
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

    def policy_command(self, observation: Mapping, noise: np.ndarray | None = None) -> np.ndarray:
        """The policy's command for this control step as it is, before ``step``'s check
        (``noise``: the chunk a plan made now starts from)."""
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

    def check_command(self, command) -> np.ndarray:
        """``command`` as it may leave the runner: the manifest's action size, every entry finite
        (else a CommandError), clipped to ``action.low`` / ``action.high``."""
        command = np.asarray(command, np.float32)
        if command.shape != self.low.shape:
            raise CommandError(f"the policy commanded shape {command.shape}; the manifest's action is {self.low.shape}")
        bad = [name for name, ok in zip(self.action_names, np.isfinite(command), strict=True) if not ok]
        if bad:
            raise CommandError(f"the policy commanded a non-finite {', '.join(bad)} ({command.tolist()}); refused")
        return np.clip(command, self.low, self.high)

    def step(self, observation: Mapping, noise: np.ndarray | None = None) -> np.ndarray:
        """One command (A,) for this control step, checked (``check_command``) before it is returned."""
        return self.check_command(self.policy_command(observation, noise))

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
    Returns the control steps taken.  A command ``step`` refuses (``CommandError``) is never
    sent: the robot is stopped and the error raised."""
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
    ONNX graph), episode by episode, and compare its commands (``policy_command``, before the
    limits) with the trained policy's: the maximum absolute difference (NaN fails it too)."""
    runner = runner or PolicyRunner(directory, threads)
    parity = runner.manifest["parity"]
    with np.load(io.BytesIO(runner.bundle.read(parity["file"]))) as data:
        record = {k: data[k] for k in data.files}
    missing = sorted({*parity["keys"], "actions", "episode_start"} - set(record))
    if missing:
        raise BundleError(f"{directory}: the parity record {parity['file']} lacks {missing}")
    if runner.sampler and "noise" not in record:
        raise BundleError(f"{directory}: a sampling policy's parity record without the noise its plans started from")
    errors = []
    for i in range(len(record["actions"])):
        if record["episode_start"][i]:
            runner.reset()
        observation = {k: record[k][i] for k in runner.manifest["parity"]["keys"]}
        noise = record["noise"][i] if "noise" in record else None
        errors.append(np.abs(runner.policy_command(observation, noise) - record["actions"][i]).max())
    return {"observations": len(errors), "max_abs_error": float(np.max(errors))}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="reap-policy", description=__doc__.split("\n\n")[0])
    parser.add_argument("bundle", help="a bundle folder (manifest.json, policy.onnx, ...)")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--sha256", default=None, help="the sha256 SHA256SUMS must have (pins the whole bundle)")
    args = parser.parse_args(argv)
    try:
        runner = PolicyRunner(args.bundle, args.threads, expected_sha256=args.sha256)
        parity = replay_parity(args.bundle, runner=runner)
    except BundleError as err:
        print(f"reap-policy: refused: {err}", file=sys.stderr)
        return EXIT_REFUSED
    tolerance = float(runner.manifest["parity"]["tolerance"])
    report = {"policy": runner.manifest["policy_id"], "sha256": runner.bundle.digest, **parity, "tolerance": tolerance}
    print(json.dumps(report, indent=2))
    return 0 if parity["max_abs_error"] <= tolerance else EXIT_PARITY


if __name__ == "__main__":
    sys.exit(main())
