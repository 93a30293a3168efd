"""Chapter 4's speed figures: the MushroomPick env step, its camera, the VAE-BC training
loop and the policy's batch-1 latency (the thesis: under 1.5 ms on a laptop CPU)."""

from __future__ import annotations

import numpy as np
import pybullet as pb

from reap.ch4.env import IMAGE_HEIGHT, IMAGE_WIDTH, EnvConfig, MushroomPickEnv, projection_matrix
from reap.ch4.expert import ScriptedExpert
from reap.core.benchmark import against_bare, latency_ms, measure_rate
from reap.core.seeding import episode_rng, seed_everything


def _expert_stepper(env: MushroomPickEnv):
    """One control step of the scripted expert per call, restarting finished episodes."""
    expert = ScriptedExpert()
    state = {"info": env.reset(options={"rng": episode_rng(0, 0)})[1]}

    def control_step() -> int:
        _, _, terminated, truncated, info = env.step(expert.act(state["info"]["state"]))
        state["info"] = info
        if terminated or truncated:
            expert.reset()
            state["info"] = env.reset(options={"rng": episode_rng(0, 1)})[1]
        return 1

    return control_step


def env_figures(seconds: float, threads: int) -> dict:
    """Env steps/s with the camera against the bare simulator calls of one step.

    The bare loop is `sim_hz / control_hz` stepSimulation calls and one getCameraImage of
    the same scene from the same viewpoint: what a step costs without the root spring,
    the hand drive, the depth corruption or the observation assembly.
    """
    env = MushroomPickEnv(EnvConfig())
    step = _expert_stepper(env)
    client, cam = env._client, env.layout.camera
    projection = projection_matrix(cam, IMAGE_WIDTH, IMAGE_HEIGHT)

    def bare_step() -> int:
        for _ in range(env._substeps):
            client.stepSimulation()
        client.getCameraImage(
            IMAGE_WIDTH,
            IMAGE_HEIGHT,
            env._camera_view(),
            projection,
            renderer=pb.ER_TINY_RENDERER,
            flags=pb.ER_NO_SEGMENTATION_MASK,
        )
        return 1

    figures = against_bare("ch4_env_step", "steps", step, bare_step, seconds)
    figures["ch4_rendered_frames_per_s"] = measure_rate(lambda: (env._render(), 1)[1], seconds)
    env.close()
    physics_only = MushroomPickEnv(EnvConfig(), render_images=False)
    control = measure_rate(_expert_stepper(physics_only), seconds)
    figures["ch4_sim_control_steps_per_s"] = control
    figures["ch4_sim_physics_steps_per_s"] = control * physics_only.config.sim_hz / physics_only.config.control_hz
    physics_only.close()
    return figures


def model_figures(seconds: float, threads: int) -> dict:
    """Training samples/s of the stage-3 loop against a bare loop, and batch-1 latency."""
    import torch

    from reap.ch4.loops import bc_step, make_loader, sized
    from reap.ch4.models.vae_bc import VAEBC, ModelConfig, Policy, bc_loss, count_parameters
    from reap.core.train import Recipe, fit

    seed_everything(0, torch_threads=threads)
    model = VAEBC(ModelConfig())
    optimiser = torch.optim.Adam(model.parameters(), lr=1e-3)
    batches = 8
    images, actions = torch.rand(64 * batches, 1, IMAGE_HEIGHT, IMAGE_WIDTH), torch.randn(64 * batches, 8)
    loader = make_loader((images, actions), 64, torch.Generator().manual_seed(0))

    def train_loop() -> int:  # one epoch of the core loop, as stage 3 runs it
        return fit(model, Recipe(epochs=1, lr=1e-3), sized(loader), bc_step(model), steps_per_epoch=batches).samples

    def bare_loop() -> int:
        for start in range(0, len(images), 64):
            x, a = images[start : start + 64], actions[start : start + 64]
            loss = bc_loss(model(x), a)
            optimiser.zero_grad(set_to_none=True)
            loss.backward()
            optimiser.step()
        return len(images)

    figures = against_bare("ch4_train", "samples", train_loop, bare_loop, seconds)
    figures["ch4_parameters"] = count_parameters(model)
    # Both observation variants share the architecture; each is timed as the policy the
    # robot would run: uint8 image in, de-normalised action out.
    rng = np.random.default_rng(0)
    for obs_key in ("gray", "depth"):
        policy = Policy(VAEBC(ModelConfig()), obs_key, np.zeros(8), np.ones(8))
        image = rng.integers(0, 256, size=(IMAGE_HEIGHT, IMAGE_WIDTH, 1), dtype=np.uint8)  # (H, W, C)
        timing = latency_ms(lambda policy=policy, image=image: policy.act(image), seconds)
        figures[f"ch4_inference_ms_batch1_{obs_key}_median"] = timing["median"]
        figures[f"ch4_inference_ms_batch1_{obs_key}_p95"] = timing["p95"]
    return figures


def training_case(config):
    """The device check's case (reap.core.device_check): the stage-3 BC step of the profile's
    first variant's VAE-BC, on a batch of the profile's size."""
    import torch

    from reap.ch4.config import ch4_variant_spec
    from reap.ch4.models.vae_bc import VAEBC, ModelConfig, bc_loss
    from reap.ch4.spec import resolve_spec
    from reap.core.device_check import TrainingCase

    variant = next(iter(config["ch4"]["variants"]))
    t = resolve_spec(ch4_variant_spec(config, variant))["train"]
    batch_size = int(t["batch_size"])

    def build():
        architecture = ModelConfig.from_train(t)
        g = torch.Generator().manual_seed(0)
        batch = {
            "images": torch.rand(batch_size, *architecture.image_shape, generator=g),
            "actions": torch.randn(batch_size, architecture.action_dim, generator=g),
        }
        return VAEBC(architecture), batch, lambda m, b: bc_loss(m(b["images"]), b["actions"])

    return TrainingCase(f"ch4 {variant}", build, batch_size, optimiser="adam", lr=float(t["lr"]))


CASES = (env_figures, model_figures)
