"""Chapter 7a's speed figures: robosuite control steps per second, without and with the two
cameras, and the four Table 7.1 pipelines' training throughput and batch-1 latency."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from reap.core.benchmark import measure_rate


def _expert_step(env) -> Callable[[], int]:
    """One control step of Lift's scripted expert per call, a new seeded episode when one ends."""
    from reap.ch7a.env import seed_reset
    from reap.ch7a.experts import make_expert

    state = {"episodes": 0, "expert": None}

    def step() -> int:
        if state["expert"] is None or state["expert"].done:
            seed_reset(env, state["episodes"])
            state["expert"] = make_expert("lift", env, np.random.default_rng(state["episodes"]))
            state["episodes"] += 1
        env.step(state["expert"].act(env))
        return 1

    return step


def robosuite_figures(seconds: float, threads: int, image_size: int = 84) -> dict:
    """Lift's control rate (20 Hz OSC steps of the simulator, its scripted expert acting) with no
    camera and with agentview + eye-in-hand rendered at ``image_size`` squared (MuJoCo EGL here)."""
    from reap.ch7a.env import CAMERAS, env_args, make_env

    figures = {}
    for label, cameras in (("no_camera", ()), ("two_cameras", CAMERAS)):
        env = make_env(env_args("Lift"), cameras=cameras, image_size=image_size)
        name = f"ch7a_lift_steps_per_s_{label}" + (f"_{image_size}px" if cameras else "")
        figures[name] = measure_rate(_expert_step(env), seconds)
        env.close()
    return figures


DEFAULT_CONFIG = Path(__file__).resolve().parents[3] / "config" / "config.yaml"


def _synthetic_batch(policy, batch: int, image_size: int, rng: np.random.Generator) -> dict:
    """A training batch of the pipeline's shapes: two frames of both cameras, proprioception, actions."""
    import torch

    from reap.ch7a.models.policy import ACTION_DIM, CAMERA_KEYS, PROPRIO_DIM

    t, a = policy.obs_horizon, policy.action_horizon
    images = {cam: torch.rand(batch, t, 3, image_size, image_size) for cam in CAMERA_KEYS}
    proprio = torch.from_numpy(rng.normal(size=(batch, t, PROPRIO_DIM)).astype(np.float32))
    actions = torch.from_numpy(rng.uniform(-1, 1, size=(batch, a, ACTION_DIM)).astype(np.float32))
    return {"images": images, "proprio": proprio, "actions": actions}


def pipeline_figures(seconds: float, threads: int, config_path: Path = DEFAULT_CONFIG) -> dict:
    """Per pipeline of the default config, at its image size: training samples/s (AdamW steps on
    batches of the configured size) and the median batch-1 latency of one ``act`` call (a Diffusion
    Policy plans its chunk with the configured denoising steps)."""
    import torch
    import yaml

    from reap.ch7a.config import pipeline_model
    from reap.ch7a.models.policy import CAMERA_KEYS, Ch7aPolicy
    from reap.core.benchmark import latency_ms
    from reap.core.nn.heads import set_inference_steps

    config = yaml.safe_load(config_path.read_text())["ch7a"]
    size, batch = int(config["data"]["image_size"]), int(config["train"]["batch_size"])
    rng = np.random.default_rng(0)
    figures = {}
    for name, entry in config["pipelines"].items():
        policy = Ch7aPolicy(pipeline_model(entry), size, seed=0)
        policy.fit_statistics(rng.uniform(-1, 1, (256, 7)), rng.normal(size=(256, 9)))
        data = _synthetic_batch(policy, batch, size, rng)
        optimizer = torch.optim.AdamW(policy.parameters(), lr=1e-4)

        def train_step(policy=policy, data=data, optimizer=optimizer) -> int:
            loss, _ = policy.loss(data)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            return batch

        figures[f"ch7a_{name}_train_samples_per_s_{size}px"] = measure_rate(train_step, seconds)
        policy.eval()
        set_inference_steps(policy.head, config["eval"]["num_inference_steps"])
        frames = {cam: rng.integers(0, 255, (policy.obs_horizon, size, size, 3), dtype=np.uint8) for cam in CAMERA_KEYS}
        proprio = rng.normal(size=(policy.obs_horizon, 9)).astype(np.float32)
        latency = latency_ms(lambda p=policy, f=frames, q=proprio: p.act(f, q), seconds, warmup=2)
        figures[f"ch7a_{name}_inference_ms_batch1_{size}px"] = latency["median"]
        figures[f"ch7a_{name}_parameters"] = int(sum(p.numel() for p in policy.parameters()))
    return figures


def training_case(config):
    """The device check's case (reap.core.device_check): ModifiedDP (else the profile's first
    pipeline) as ch7a-train builds it, on a batch of both cameras at the profile's image size."""
    from reap.ch7a.config import ch7a_pipeline_spec
    from reap.ch7a.models.policy import ACTION_DIM, PROPRIO_DIM, Ch7aPolicy
    from reap.core.device_check import TrainingCase, pick

    ch7a = config["ch7a"]
    pipeline = pick(ch7a["pipelines"], "ModifiedDP")
    spec = ch7a_pipeline_spec(config, pipeline)
    size, batch_size = int(ch7a["data"]["image_size"]), int(spec["train"]["batch_size"])

    def build():
        rng = np.random.default_rng(0)
        policy = Ch7aPolicy(spec["model"], size, seed=0)
        policy.seed_mesh(0)
        policy.fit_statistics(rng.uniform(-1, 1, (256, ACTION_DIM)), rng.normal(size=(256, PROPRIO_DIM)))
        return policy, _synthetic_batch(policy, batch_size, size, rng), lambda p, b: p.loss(b)[0]

    return TrainingCase(f"ch7a {pipeline}", build, batch_size, optimiser="adamw", lr=float(spec["train"]["lr"]))


CASES = (robosuite_figures, pipeline_figures)
