"""Chapter 7b's speed figures: the Boosting tracker's update per camera frame, the scene's
30 Hz camera step, and each pipeline's batch-1 latency (one plan, the configured denoising steps)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from reap.core.benchmark import latency_ms, measure_rate

DEFAULT_CONFIG = Path(__file__).resolve().parents[3] / "config" / "config.yaml"


def tracker_figures(seconds: float, threads: int) -> dict:
    """Tracker update (ms per frame) on rendered frames of a scene the gripper sweeps across,
    and the scene's camera rate (30 Hz steps with a frame rendered, frames/s)."""
    from reap.ch7b.goal import TargetTracker
    from reap.ch7b.scene import GoalSceneConfig, sample_goal_layout
    from reap.sims.xarm.pick import XArmPickEnv

    env = XArmPickEnv()
    try:
        layout = sample_goal_layout(env.config, GoalSceneConfig(), np.random.default_rng(0))
        obs, info = env.reset(options={"layout": layout, "control_hz": 30.0})
        first = env.project(info["state"]["cap_centre"])  # the target's pixel in the first frame
        sweep = np.array([0.01, 0.01, -0.01, 0.1, 0.0], np.float32)
        frames = [obs["rgb"]]

        def camera_step() -> int:
            frames.append(env.step(sweep)[0]["rgb"])
            return 1

        rate = measure_rate(camera_step, seconds)
    finally:
        env.close()
    state = {"tracker": TargetTracker(frames[0], first), "i": 0}

    def update() -> None:
        state["i"] = state["i"] % (len(frames) - 1) + 1
        if state["i"] == 1:
            state["tracker"] = TargetTracker(frames[0], first)
        state["tracker"].update(frames[state["i"]])

    timing = latency_ms(update, seconds, warmup=2)
    return {"ch7b_camera_steps_per_s_30hz": rate, "ch7b_tracker_update_ms_median": timing["median"]}


def pipeline_figures(seconds: float, threads: int, config_path: Path = DEFAULT_CONFIG) -> dict:
    """Batch-1 latency of one ``act`` call (a whole plan) and the parameter count of every
    (pipeline, goal mode) of the default config."""
    import yaml

    from reap.ch7b.config import ch7b_pipeline_spec, ch7b_runs
    from reap.ch7b.models import Ch7bPolicy
    from reap.core.nn.heads import set_inference_steps

    config = yaml.safe_load(config_path.read_text())
    rng = np.random.default_rng(0)
    figures = {}
    for pipeline, mode in ch7b_runs(config):
        policy = Ch7bPolicy(ch7b_pipeline_spec(config, pipeline, mode)["model"]).eval()
        policy.seed_mesh(0)
        set_inference_steps(policy.head, config["ch7b"]["eval"]["num_inference_steps"])
        t = policy.obs_horizon
        rgb = rng.integers(0, 255, (t, 56, 84, 3), dtype=np.uint8)
        pixels = np.full((t, 2), 30.0, np.float32)
        proprio = np.zeros((t, policy.proprio_dim), np.float32)
        latency = latency_ms(lambda p=policy, r=rgb, x=pixels, q=proprio: p.act(r, x, q), seconds, warmup=2)
        figures[f"ch7b_{pipeline}_{mode}_inference_ms_batch1"] = latency["median"]
        figures[f"ch7b_{pipeline}_{mode}_parameters"] = int(sum(p.numel() for p in policy.parameters()))
    return figures


def probe_figures(seconds: float, threads: int, config_path: Path = DEFAULT_CONFIG) -> dict:
    """Seconds per training step of the RepL localisation probe (``reap ch7b-probe-repl``):
    chapter 7b's RepL encoder and DP's ResNet18 at the probe's batch, coordinates mode."""
    import torch

    from reap.ch7b import probe

    settings = probe.load_ch7b_settings(config_path)
    opt = settings["optimiser"]
    cfg, batch = probe.SceneConfig(), int(opt["batch_size"])
    data = probe.ProbeData(probe.draw_scenes(batch, 0, cfg), "coords", cfg, settings["goal"])
    rows = data.batch(torch.arange(batch))
    figures = {}
    for variant in ("repl", "resnet18-average"):
        net = probe.ProbeNet(probe.variant_encoder_spec(variant, settings["encoder"]), "coords", cfg)
        optimiser = torch.optim.AdamW(net.parameters(), lr=float(opt["lr"]), weight_decay=float(opt["weight_decay"]))
        step = lambda n=net, o=optimiser: probe.training_step(n, o, rows, opt["grad_clip"])  # noqa: E731
        figures[f"ch7b_probe_{variant}_ms_per_step_batch{batch}"] = latency_ms(step, seconds, warmup=2)["median"]
    return figures


def training_case(config):
    """The device check's case (reap.core.device_check): ModifiedDP with coordinates (else the
    profile's first pipeline and mode) as ch7b-train builds it, on a batch of the profile's size."""
    import torch

    from reap.ch7b.config import ch7b_pipeline_spec, ch7b_runs
    from reap.ch7b.models import ACTION_DIM, Ch7bPolicy
    from reap.core.device_check import TrainingCase, pick

    pipeline, mode = pick(ch7b_runs(config), ("ModifiedDP", "coords"))
    spec = ch7b_pipeline_spec(config, pipeline, mode)
    batch_size = int(spec["train"]["batch_size"])

    def build():
        rng = np.random.default_rng(0)
        policy = Ch7bPolicy(spec["model"], seed=0)
        policy.seed_mesh(0)
        policy.fit_statistics(rng.uniform(-1, 1, (256, ACTION_DIM)), rng.normal(size=(256, policy.proprio_dim)))
        g = torch.Generator().manual_seed(0)
        t, (h, w) = policy.obs_horizon, policy.image_shape
        batch = {
            "images": torch.rand(batch_size, t, policy.channels, h, w, generator=g),
            "pixels": torch.rand(batch_size, t, 2, generator=g) * 2 - 1,
            "proprio": torch.randn(batch_size, t, policy.proprio_dim, generator=g),
            "actions": torch.rand(batch_size, policy.action_horizon, ACTION_DIM, generator=g) * 2 - 1,
        }
        return policy, batch, lambda p, b: p.loss(b)[0]

    return TrainingCase(f"ch7b {pipeline}/{mode}", build, batch_size, optimiser="adamw", lr=float(spec["train"]["lr"]))


CASES = (tracker_figures, pipeline_figures, probe_figures)
