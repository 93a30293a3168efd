"""Chapter 5's speed figures: the xArm env step at 3 Hz with its camera, the parameter
count and batch-1 latency of the eight Table 5.1 models, and training throughput per head
(Diffusion Policy at three U-Net widths: what config.yaml's choice of 32-64-128 rests on)."""

from __future__ import annotations

import numpy as np

from reap.core.benchmark import against_bare, measure_rate
from reap.core.seeding import episode_rng
from reap.sims.xarm.expert import PickExpert
from reap.sims.xarm.pick import XArmPickEnv, hold_physics_steps

CONTROL_HZ = 3.0  # the policies' rate


def env_figures(seconds: float, threads: int) -> dict:
    """Env steps/s (3 Hz, camera on) against the bare simulator calls of one step: the same
    number of stepSimulation calls and one getCameraImage of the same scene and lighting,
    without the arm's inverse kinematics and drive, the bond or the observation."""
    env = XArmPickEnv()
    expert = PickExpert()
    state = {"info": env.reset(options={"rng": episode_rng(0, 0), "control_hz": CONTROL_HZ})[1]}

    def step() -> int:
        _, _, terminated, truncated, info = env.step(expert.act(state["info"]["state"]))
        state["info"] = info
        if terminated or truncated:
            expert.reset()
            state["info"] = env.reset(options={"rng": episode_rng(0, 1), "control_hz": CONTROL_HZ})[1]
        return 1

    client = env._client

    def bare_step() -> int:
        for _ in range(hold_physics_steps(env.steps, env.config.sim_hz, CONTROL_HZ)):
            client.stepSimulation()
        env.camera_image()
        return 1

    figures = against_bare("ch5_env_step", "steps", step, bare_step, seconds)
    env.close()
    return figures


def model_figures(seconds: float, threads: int, repeats: int = 10) -> dict:
    """Parameter count and batch-1 latency (one act() call) of the eight Table 5.1 models.

    Diffusion Policy's act() plans a chunk of 8 actions with the default 100 denoising
    steps, so its figure is per chunk, as the thesis compares them.
    """
    from reap.ch5.models import DEFAULT_VARIANTS, build_policy, count_parameters, inference_latency_ms, variant_spec

    figures = {}
    rng = np.random.default_rng(0)
    for name in DEFAULT_VARIANTS:
        policy = build_policy(variant_spec(name), fit_actions=rng.normal(size=(256, 5)).astype(np.float32))
        figures[f"ch5_{name}_parameters"] = count_parameters(policy)["total"]
        figures[f"ch5_{name}_inference_ms_batch1"] = inference_latency_ms(policy, repeats=repeats, warmup=2)
    return figures


#: U-Net widths whose training throughput is reported (the default profile trains 32-64-128)
DP_WIDTHS = ((64, 128, 256), (32, 64, 128), (16, 32, 64))


def training_figures(seconds: float, threads: int, batch_size: int = 64) -> dict:
    """Training samples/s (one optimiser step of Adam on a batch of windows, as ch5-train takes
    it) of ConvDense, ConvBeT and ConvDP at each of ``DP_WIDTHS``, with random images."""
    from reap.ch5.models import build_policy, variant_spec

    figures = {}
    models = [("ConvDense", "ConvDense", {}), ("ConvBeT", "ConvBeT", {})] + [
        (f"ConvDP_{'-'.join(map(str, w))}", "ConvDP", {"head": {"down_dims": list(w)}}) for w in DP_WIDTHS
    ]
    rng = np.random.default_rng(0)
    for label, variant, over in models:
        policy = build_policy(variant_spec(variant, over), fit_actions=rng.normal(size=(256, 5)).astype(np.float32))
        figures[f"ch5_{label}_train_samples_per_s"] = measure_rate(_training_step(policy, batch_size), seconds)
        figures[f"ch5_{label}_head_parameters"] = int(sum(p.numel() for p in policy.head.parameters()))
    return figures


def _random_windows(policy, batch_size: int) -> dict:
    """A seeded batch of random training windows of ``policy``'s shapes, as ch5-train batches them."""
    import torch

    g = torch.Generator().manual_seed(0)
    t_obs, t_act = policy.obs_horizon, policy.action_horizon
    return {
        "obs": torch.rand((batch_size, t_obs, *policy.image_shape), generator=g),
        "actions": torch.randn((batch_size, t_act, policy.action_dim), generator=g),
        "proprio": torch.rand((batch_size, t_obs, policy.proprio_dim), generator=g),
    }


def _training_step(policy, batch_size: int):
    """One Adam step of ``policy`` on a fixed batch of random windows; returns the samples it took."""
    import torch

    batch = _random_windows(policy, batch_size)
    optimiser = torch.optim.Adam(policy.trainable_parameters(), lr=1e-3)

    def step() -> int:
        optimiser.zero_grad()
        policy.loss(batch)[0].backward()
        optimiser.step()
        return batch_size

    return step


def training_case(config, variant: str | None = None):
    """The device check's case (reap.core.device_check): ``variant``, else the profile's
    Diffusion Policy row (else its first row), as ch5-train builds it, on a batch of the
    profile's size."""
    from reap.ch5.config import ch5_variant_spec
    from reap.ch5.models import build_policy
    from reap.ch5.spec import resolve_train_spec
    from reap.core.device_check import TrainingCase, pick

    variant = variant or pick(config["ch5"]["variants"], "ConvDP")
    resolved = resolve_train_spec(variant, ch5_variant_spec(config, variant), 0)
    t = resolved["train"]
    batch_size = int(t["batch_size"])

    def build():
        fit_actions = np.random.default_rng(0).normal(size=(256, 5)).astype(np.float32)
        policy = build_policy(resolved["model"], fit_actions=fit_actions)
        return policy, _random_windows(policy, batch_size), lambda p, b: p.loss(b)[0]

    return TrainingCase(f"ch5 {variant}", build, batch_size, optimiser="adam", lr=float(t["lr"]))


CASES = (env_figures, model_figures, training_figures)
