"""Chapter 5's speed figures: the xArm env step at 3 Hz with its camera, and the parameter
count and batch-1 latency of the eight Table 5.1 models."""

from __future__ import annotations

import numpy as np

from reap.core.benchmark import against_bare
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


CASES = (env_figures, model_figures)
