"""Chapter 5's bundles: the xArm6 policies, whatever their head.

- **Dense**: one graph from the frames and the proprioception to the actions.
- **BeT** (its argmax decoding, as trained and evaluated): the same, with the k-means bin
  centres inside the graph (ArgMax + Gather).  BeT is causal and reads a short history as it
  is at an episode start, so its graph takes any history length up to its window and the
  manifest tells the runner not to pad.
- **Diffusion Policy** (DDIM, deterministic given its starting noise): ``policy.onnx`` gives
  the observation features the denoiser is conditioned on and ``denoiser.onnx`` is the noise
  prediction network; the runner runs the reverse process with the scheduler's constants
  from the manifest (every timestep and cumulative alpha, the x0 clipping) and undoes the
  actions' standardisation.  The parity record keeps the noise each eager plan started from,
  so the same noise must give the same plan.

Sampled decoding (BeT's ``sample: true``, DDPM's stochastic steps) draws from torch's
generator inside the network; those are refused rather than exported with behaviour the
runner would not reproduce.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import torch
from torch import nn

from reap.bundle.adapters.base import Adapter, BundleExportError, Graph, pinhole_intrinsics, standardisation
from reap.bundle.sim_robot import SimulatedRobot
from reap.ch5.evaluate import AgentPolicy, set_inference_steps
from reap.ch5.models.builder import load_checkpoint, policy_from_checkpoint
from reap.ch5.models.policy import Ch5Policy, RolloutAgent, inference_latency_ms
from reap.ch5.rollout import EVAL_CONTROL_HZ, evaluation_trials
from reap.sims.xarm.pick import IMAGE_HEIGHT, IMAGE_WIDTH, XArmPickConfig, XArmPickEnv
from reap.sims.xarm.proprio import PROPRIO_FEATURES

BUNDLED_HEADS = ("dense", "bet", "diffusion")
FEATURE_NAMES = {"z": ["z"], "yaw": ["sin(yaw)", "cos(yaw)"], "grip": ["grip"]}


class Ch5Graph(nn.Module):
    """(frames (1, T, 3, H, W) in [0, 1], raw proprio features (1, T, P)) -> actions (1, H_a, A)
    in robot units: the whole of ``Ch5Policy.act`` but the history and the uint8 scaling."""

    def __init__(self, policy: Ch5Policy):
        super().__init__()
        self.policy = policy

    def embed(self, frames: torch.Tensor, proprio: torch.Tensor) -> torch.Tensor:
        b, t = frames.shape[0], frames.shape[1]
        emb = self.policy.encode(frames.reshape(b * t, *frames.shape[2:]))[0].reshape(b, t, -1)
        return self.policy._with_proprio(emb, proprio if self.policy.proprio_dim else None)

    def forward(self, frames: torch.Tensor, proprio: torch.Tensor) -> torch.Tensor:
        actions = self.policy.head.predict(self.embed(frames, proprio))
        return actions * self.policy.action_std + self.policy.action_mean


class Ch5ConditionGraph(Ch5Graph):
    """A diffusion policy's observation side: (frames, proprio) -> the features (1, C) every
    denoising step is conditioned on."""

    def forward(self, frames: torch.Tensor, proprio: torch.Tensor) -> torch.Tensor:
        return self.policy.head._cond(self.embed(frames, proprio))


class DenoiserGraph(nn.Module):
    """(noisy chunk (1, H, A), timestep (1,) int64, condition (1, C)) -> the denoiser's prediction
    (1, H, A): the noise, the clean chunk or v, as the manifest's ``sampler.prediction`` says."""

    def __init__(self, head):
        super().__init__()
        self.unet = head.unet

    def forward(self, sample: torch.Tensor, timestep: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        return self.unet(sample, timestep, cond)


def ddim_constants(head) -> dict:
    """The reverse process the head's DDIM sampler runs at its ``num_inference_steps``: each
    step's timestep and the cumulative alphas at it and at the step it goes to
    (diffusers' ``DDIMScheduler.step``, eta 0)."""
    sampler = head.sampler
    sampler.set_timesteps(head.num_inference_steps)
    ratio = sampler.config.num_train_timesteps // sampler.num_inference_steps
    cumprod = sampler.alphas_cumprod
    timesteps = [int(t) for t in sampler.timesteps]
    prev = [float(cumprod[t - ratio]) if t - ratio >= 0 else float(sampler.final_alpha_cumprod) for t in timesteps]
    return {
        "type": "ddim",
        "eta": 0.0,
        "prediction": head.prediction_type,
        "timesteps": timesteps,
        "alpha_prod_t": [float(cumprod[t]) for t in timesteps],
        "alpha_prod_prev": prev,
        "clip_sample_range": head.clip_range,
    }


class SampledController(AgentPolicy):
    """The eager diffusion policy as chapter 5's evaluation runs it, exposing the noise each
    step's plan starts from (the generator's next draw, taken from a copy of its state)."""

    noise: np.ndarray | None = None

    def __call__(self, obs: dict) -> np.ndarray:
        policy, peek = self.agent.policy, torch.Generator()
        peek.set_state(self.agent.generator.get_state())
        self.noise = torch.randn((1, policy.action_horizon, policy.action_dim), generator=peek).numpy()
        return super().__call__(obs)


class Ch5Adapter(Adapter):
    chapter = "ch5"
    trained_on = "scripted-expert demonstrations"
    input_names = ("frames", "proprio")
    noise_seed: int | None = None  # the evaluation's sampling seed (prepare)

    def load(self, model_path):
        ckpt = load_checkpoint(model_path)
        return policy_from_checkpoint(ckpt), ckpt.get("meta") or {}

    def prepare(self, policy: Ch5Policy, eval_record: Mapping) -> None:
        set_inference_steps(policy, eval_record.get("num_inference_steps"))
        self.noise_seed = int(eval_record.get("seed", policy.inference_seed))  # evaluate_ch5's RolloutAgent seed

    def check(self, policy: Ch5Policy) -> None:
        head = policy.spec["head"]
        if head["type"] not in BUNDLED_HEADS:
            raise BundleExportError(f"{policy.name}: no bundles for a {head['type']!r} head ({BUNDLED_HEADS})")
        if head["type"] == "bet" and policy.head.sample:
            raise BundleExportError(
                f"{policy.name}: its BeT head samples its bins (sample: true) from torch's generator; bundles "
                "hold the argmax decoding (the runner would not reproduce the sampling)"
            )
        if head["type"] == "diffusion" and policy.head.sampler_name != "ddim":
            raise BundleExportError(
                f"{policy.name}: its {policy.head.sampler_name!r} sampler adds noise at every step; bundles hold "
                "DDIM's deterministic reverse process (the runner would not reproduce the sampling)"
            )

    def _diffusion(self, policy: Ch5Policy) -> bool:
        return policy.spec["head"]["type"] == "diffusion"

    def graph(self, policy: Ch5Policy) -> nn.Module:
        return (Ch5ConditionGraph if self._diffusion(policy) else Ch5Graph)(policy).eval()

    def graphs(self, policy: Ch5Policy) -> list[Graph]:
        if not self._diffusion(policy):
            (graph,) = super().graphs(policy)
            if not policy.head.fixed_history:  # BeT: any history up to its window
                graph.dynamic_axes = {"frames": {1: "history"}, "proprio": {1: "history"}}
            return [graph]
        cond = Ch5ConditionGraph(policy).eval()
        example = self.example_inputs(policy)
        with torch.no_grad():
            c = cond(*example)
        noise = torch.randn((1, policy.action_horizon, policy.action_dim), generator=torch.Generator().manual_seed(1))
        return [
            Graph("policy", cond, example, self.input_names, ("cond",)),
            Graph("denoiser", DenoiserGraph(policy.head).eval(), (noise, torch.tensor([7]), c),
                  ("sample", "timestep", "cond"), ("prediction",)),
        ]  # fmt: skip

    def example_inputs(self, policy: Ch5Policy):
        g = torch.Generator().manual_seed(0)
        frames = torch.rand((1, policy.obs_horizon, *policy.image_shape), generator=g)
        proprio = torch.rand((1, policy.obs_horizon, policy.proprio_dim), generator=g)
        return frames, proprio

    def _outputs(self, policy: Ch5Policy) -> dict:
        if self._diffusion(policy):
            with torch.no_grad():
                width = int(Ch5ConditionGraph(policy)(*self.example_inputs(policy)).shape[-1])
            return {"cond": {"shape": [1, width], "dtype": "float32",
                             "note": "observation features; the denoiser's condition"}}  # fmt: skip
        return {"actions": {"shape": [1, policy.exec_horizon, policy.action_dim], "dtype": "float32",
                            "note": "robot units; de-standardised inside the graph"}}  # fmt: skip

    def _sampler(self, policy: Ch5Policy) -> dict:
        return {
            **ddim_constants(policy.head),
            "denoiser_onnx": "denoiser.onnx",
            "denoiser_torchscript": "denoiser.ts",
            "chunk_shape": [policy.action_horizon, policy.action_dim],
            "exec_start": policy.obs_horizon - 1,  # the current frame's action
            "seed": policy.inference_seed if self.noise_seed is None else self.noise_seed,
            "noise": "standard normal (1, *chunk_shape) per plan; the runner draws it from numpy's "
            "default_rng(seed), restarted each episode (the trained policy drew torch's, so closed-loop "
            "trials pair by scene, not by noise); parity.npz holds the eager plans' noise",
            "actions": "chunk[exec_start : exec_start + exec_horizon] * action_std + action_mean",
        }

    def spec(self, policy: Ch5Policy) -> dict:
        config = XArmPickConfig()
        cam = config.camera
        t = policy.obs_horizon
        extra = {"sampler": self._sampler(policy)} if self._diffusion(policy) else {}
        return {
            **extra,
            "control_hz": EVAL_CONTROL_HZ,
            "inputs": {
                "frames": {"shape": [1, t, *policy.image_shape], "dtype": "float32", "layout": "N T C H W",
                           "range": [0.0, 1.0]},
                "proprio": {"shape": [1, t, policy.proprio_dim], "dtype": "float32",
                            "note": "raw features; standardised inside the graph"},
            },
            "outputs": self._outputs(policy),
            "standardisation": standardisation(
                proprio_mean=policy.proprio_mean, proprio_std=policy.proprio_std,
                action_mean=policy.action_mean, action_std=policy.action_std,
            ),
            "observation": {
                "horizon": t,
                "history_padding": bool(policy.head.fixed_history),
                "image": {"key": "rgb", "shape": [IMAGE_HEIGHT, IMAGE_WIDTH, 3], "dtype": "uint8", "colour": "RGB",
                          "camera": "eye-in-hand",
                          "intrinsics": {**pinhole_intrinsics(cam.fov_deg, IMAGE_WIDTH, IMAGE_HEIGHT),
                                         "near_m": cam.near, "far_m": cam.far},
                          "mount": {"offset_x_m": cam.offset_x, "offset_z_m": cam.offset_z,
                                    "pitch_deg": math.degrees(cam.pitch)}},
                "proprio": {
                    "keys": list(policy.proprio_keys),
                    "features": [n for k in policy.proprio_keys for n in FEATURE_NAMES[k]],
                    "dim": sum(PROPRIO_FEATURES[k] for k in policy.proprio_keys),
                    "from": {"ee_pos": "TCP position (m), z above the table", "ee_yaw": "gripper yaw (rad)",
                             "grip": "pad opening, 1 open .. 0 shut"},
                },
                "readings": ["rgb", "ee_pos", "ee_yaw", "grip"],
            },
            "action": {
                "names": ["v_x", "v_y", "v_z", "omega_yaw", "close"],
                "units": ["m/s", "m/s", "m/s", "rad/s", "trigger (closed above close_threshold)"],
                "frames": "v_x, v_y in the gripper's own frame (its yaw); v_z vertical; roll and pitch held at 0",
                "low": [-config.max_linear_speed] * 3 + [-config.max_yaw_rate, 0.0],
                "high": [config.max_linear_speed] * 3 + [config.max_yaw_rate, 1.0],
                "close_threshold": config.close_threshold,
                "exec_horizon": policy.exec_horizon,
            },
            "robot": "xArm6 with a two-finger gripper and an eye-in-hand camera (xarm_driver.py)",
        }  # fmt: skip

    def eager_controller(self, policy: Ch5Policy):
        agent = RolloutAgent(policy, seed=self.noise_seed)
        return (SampledController if self._diffusion(policy) else AgentPolicy)(agent)

    def robots(self, eval_record: Mapping, trials: int, max_seconds: float | None = None):
        seconds = float(eval_record["max_seconds"] if max_seconds is None else max_seconds)
        env = XArmPickEnv(XArmPickConfig(max_seconds=seconds))
        try:
            for trial in evaluation_trials(int(eval_record["eval_seed"]), trials):
                yield SimulatedRobot(env, mockup_id=trial.mockup_id, control_hz=EVAL_CONTROL_HZ, rng=trial.rng)
        finally:
            env.close()

    def evaluation(self, eval_record: Mapping) -> dict:
        return {
            "environment": "simulation (reap.sims.xarm.pick, PyBullet)",
            "eval_seed": int(eval_record["eval_seed"]),
            "max_seconds": float(eval_record["max_seconds"]),
            "inference_ms_batch1_eager": eval_record.get("inference_ms_batch1"),
        }

    def eager_latency_ms(self, policy: Ch5Policy) -> float:
        return inference_latency_ms(policy, repeats=50)
