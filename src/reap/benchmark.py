"""Speed figures: simulator steps/s, rendered frames/s, training samples/s, inference latency.

Speed is measured here and reported, never asserted in tests: machines differ.  Every
figure is the median over repeated timed windows of `seconds` each, after a warm-up.
"""

from __future__ import annotations

import json
import platform
import statistics
import time

import numpy as np

from reap.envs.mushroom_pick import EnvConfig, MushroomPickEnv
from reap.experts.scripted import ScriptedExpert
from reap.seeding import episode_rng, seed_everything


def _rate(work, seconds: float, repeats: int = 3) -> float:
    """Median of `repeats` windows of (units of work done) / (seconds spent)."""
    work()  # warm-up
    rates = []
    for _ in range(repeats):
        done, started = 0, time.perf_counter()
        while time.perf_counter() - started < seconds / repeats:
            done += work()
        rates.append(done / (time.perf_counter() - started))
    return statistics.median(rates)


def simulator_rates(seconds: float) -> dict:
    """Physics-only control steps/s (no camera) and raw pybullet stepSimulation calls/s."""
    env = MushroomPickEnv(EnvConfig(), render_images=False)
    expert = ScriptedExpert()
    state = {"info": env.reset(options={"rng": episode_rng(0, 0)})[1]}

    def control_step():
        _, _, terminated, truncated, info = env.step(expert.act(state["info"]["state"]))
        state["info"] = info
        if terminated or truncated:
            expert.reset()
            state["info"] = env.reset(options={"rng": episode_rng(0, 1)})[1]
        return 1

    control = _rate(control_step, seconds)
    physics = control * env.config.sim_hz / env.config.control_hz
    env.close()
    return {"sim_control_steps_per_s": control, "sim_physics_steps_per_s": physics}


def render_rate(seconds: float) -> dict:
    env = MushroomPickEnv(EnvConfig())
    env.reset(options={"rng": episode_rng(0, 0)})

    def frame():
        env._render()  # grayscale + noisy depth from one tiny-renderer call
        return 1

    rate = _rate(frame, seconds)
    env.close()
    return {"rendered_frames_per_s": rate}


def model_rates(seconds: float, threads: int) -> dict:
    """Training samples/s (batch 64, stage 3) and batch-1 latency of each chapter-4 model."""
    import torch

    from reap.models.vae_bc import ModelConfig, Policy, VAEBC, count_parameters

    seed_everything(0, torch_threads=threads)
    figures = {}
    model = VAEBC(ModelConfig())
    optimiser = torch.optim.Adam(model.parameters(), lr=1e-3)
    images = torch.rand(64, 1, 61, 89)
    actions = torch.randn(64, 8)

    def train_batch():
        optimiser.zero_grad()
        loss = torch.nn.functional.mse_loss(model(images), actions)
        loss.backward()
        optimiser.step()
        return images.shape[0]

    figures["train_samples_per_s"] = _rate(train_batch, seconds)
    figures["parameters"] = count_parameters(model)
    # Both observation variants share the architecture; each is timed as the policy the
    # robot would run: uint8 image in, de-normalised action out.
    rng = np.random.default_rng(0)
    for obs_key in ("gray", "depth"):
        policy = Policy(VAEBC(ModelConfig()), obs_key, np.zeros(8), np.ones(8))
        image = rng.integers(0, 256, size=(61, 89), dtype=np.uint8)
        latencies = []
        for _ in range(20):
            policy.act(image)
        deadline = time.perf_counter() + seconds
        while time.perf_counter() < deadline:
            started = time.perf_counter()
            policy.act(image)
            latencies.append((time.perf_counter() - started) * 1000)
        figures[f"inference_ms_batch1_{obs_key}_median"] = statistics.median(latencies)
        figures[f"inference_ms_batch1_{obs_key}_p95"] = float(np.percentile(latencies, 95))
    return figures


def ch5_model_figures(repeats: int = 10) -> dict:
    """Parameter count and batch-1 latency (one act() call) of the eight Table 5.1 models.

    Diffusion Policy's act() plans a chunk of 8 actions with the default 100 denoising
    steps, so its figure is per chunk, as the thesis compares them.
    """
    from reap.models.ch5 import DEFAULT_VARIANTS, build_policy, count_parameters, inference_latency_ms, variant_spec

    figures = {}
    rng = np.random.default_rng(0)
    for name in DEFAULT_VARIANTS:
        policy = build_policy(variant_spec(name), fit_actions=rng.normal(size=(256, 5)).astype(np.float32))
        counts = count_parameters(policy)
        figures[f"ch5_{name}_parameters"] = counts["total"]
        figures[f"ch5_{name}_inference_ms_batch1"] = inference_latency_ms(policy, repeats=repeats, warmup=2)
    return figures


def ch6_model_figures(repeats: int = 10) -> dict:
    """Parameter count and batch-1 latency (one prediction from a 5-frame history) of the
    chapter-6 models at the thesis's sizes (Table 6.1), and of yolo-vs's detector + controller."""
    from reap.evaluate.ch6 import latency_ms
    from reap.evaluate.ch6_predictors import make_predictor
    from reap.models.ch6 import VARIANTS, build_model, count_parameters, variant_spec

    figures = {}
    for name in VARIANTS:
        model = build_model(variant_spec(name)).eval()
        figures[f"ch6_{name}_parameters"] = count_parameters(model)["total"]
        figures[f"ch6_{name}_inference_ms_batch1"] = latency_ms(make_predictor(model), repeats=repeats, warmup=2)
    return figures


def run_benchmarks(seconds: float = 3.0, out: str | None = None, threads: int = 1) -> dict:
    import torch

    results = {
        "machine": {"python": platform.python_version(), "processor": platform.processor() or platform.machine(),
                    "torch": torch.__version__, "torch_threads": threads},
        **simulator_rates(seconds),
        **render_rate(seconds),
        **model_rates(seconds, threads),
        **ch5_model_figures(),
        **ch6_model_figures(),
    }
    width = max(len(k) for k in results)
    for key, value in results.items():
        shown = f"{value:,.2f}" if isinstance(value, float) else value
        print(f"{key:<{width}}  {shown}")
    if out:
        with open(out, "w") as handle:
            json.dump(results, handle, indent=2)
    return results
