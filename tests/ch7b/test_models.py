"""Chapter 7b's pipelines: each goal mode reaches the head, and every parameter learns."""

import numpy as np
import pytest
import torch

from reap.ch7b.goal import RED, WHITE
from reap.ch7b.models import Ch7bPolicy, goal_frames
from reap.core.nn.repl import SHIFT_INVARIANT

pytestmark = pytest.mark.numerics

HEAD = {"type": "diffusion", "obs_horizon": 2, "pred_horizon": 8, "action_steps": 4, "down_dims": [16, 32]}
PIPELINES = {
    "DP-drawn": {"encoder": {"type": "resnet18", "norm": "group"}, "goal": {"mode": "drawn"}, "head": HEAD},
    "DP-map": {"encoder": {"type": "resnet18", "norm": "group"}, "goal": {"mode": "map"}, "head": HEAD},
    "ModifiedDP-coords": {
        "encoder": {"type": "repl", "slots": 3, "layers": 1, "resnet_norm": "group"},
        "goal": {"mode": "coords"},
        "head": HEAD,
    },
    "DP-without-frames": {
        "encoder": {"type": "resnet18", "norm": "group"},
        "frames": "blank",
        "goal": {"mode": "drawn"},
        "head": HEAD,
    },
}


def _batch(policy, b=3, seed=0):
    rng = np.random.default_rng(seed)
    t, a = policy.obs_horizon, policy.action_horizon
    rgb = rng.integers(0, 255, (b, t, 56, 84, 3), dtype=np.uint8)
    pixels = rng.uniform([5, 5], [79, 51], (b, t, 2)).astype(np.float32)
    frames = [policy.frames_tensor(r, p) for r, p in zip(rgb, pixels)]
    return {
        "images": torch.stack(frames),
        "pixels": torch.stack([policy.pixel_features(p) for p in pixels]),
        "proprio": torch.randn(b, t, policy.proprio_dim),
        "actions": torch.randn(b, a, 5),
    }


@pytest.mark.parametrize("name", sorted(PIPELINES))
def test_every_pipeline_trains_every_parameter_and_acts(name):
    torch.manual_seed(0)
    policy = Ch7bPolicy(PIPELINES[name])
    policy.seed_mesh(0)
    loss, _ = policy.loss(_batch(policy))
    loss.backward()
    frozen = [
        n
        for n, p in policy.named_parameters()
        if n.removeprefix("encoder.") not in SHIFT_INVARIANT and (p.grad is None or not p.grad.abs().sum() > 0)
    ]
    assert not frozen, frozen
    policy.eval()
    rng = np.random.default_rng(1)
    actions = policy.act(
        rng.integers(0, 255, (2, 56, 84, 3), dtype=np.uint8),
        np.array([[40.0, 30.0], [41.0, 29.0]], np.float32),
        np.zeros((2, policy.proprio_dim), np.float32),
        generator=torch.Generator().manual_seed(0),
    )
    assert actions.shape == (4, 5) and np.isfinite(actions).all()


def test_the_pixel_reaches_the_head_in_every_mode():
    """Moving the target pixel alone changes the head's input, whichever way it is given."""
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (2, 56, 84, 3), dtype=np.uint8)
    here, there = np.array([[20.0, 15.0]] * 2, np.float32), np.array([[60.0, 40.0]] * 2, np.float32)
    for name, spec in PIPELINES.items():
        policy = Ch7bPolicy(spec).eval()
        policy.seed_mesh(0)

        def emb(pixels, policy=policy):
            frames = policy.frames_tensor(rgb, pixels)
            return policy.embed(
                frames[None],
                policy.pixel_features(pixels)[None],
                torch.zeros(1, 2, policy.proprio_dim),
            )

        with torch.no_grad():
            assert not torch.allclose(emb(here), emb(there)), name


def test_goal_frames_draw_the_cross_or_add_the_map_channel():
    rgb = np.zeros((1, 56, 84, 3), np.uint8)
    pixels = np.array([[30.0, 20.0]], np.float32)
    drawn = goal_frames(rgb, pixels, PIPELINES["DP-drawn"])
    assert drawn.shape == (1, 56, 84, 3) and tuple(drawn[0, 20, 30]) == RED
    mapped = goal_frames(rgb, pixels, PIPELINES["DP-map"])
    assert mapped.shape == (1, 56, 84, 4) and mapped[0, 20, 30, 3] == 255 and mapped[0, 0, 83, 3] < 10
    assert (goal_frames(rgb, pixels, PIPELINES["ModifiedDP-coords"]) == rgb).all()


def test_without_frames_the_encoder_sees_only_a_white_cross_on_black():
    rgb = np.random.default_rng(0).integers(0, 255, (1, 56, 84, 3), dtype=np.uint8)
    pixels = np.array([[30.0, 20.0]], np.float32)
    blank = goal_frames(rgb, pixels, PIPELINES["DP-without-frames"])
    assert tuple(blank[0, 20, 30]) == WHITE and tuple(blank[0, 20, 27]) == WHITE
    assert set(np.unique(blank)) == {0, 255}  # nothing of the camera image is left
    other = goal_frames(255 - rgb, pixels, PIPELINES["DP-without-frames"])
    assert (blank == other).all()


def test_bad_goal_modes_and_frame_sources_are_refused():
    with pytest.raises(ValueError, match="goal mode"):
        Ch7bPolicy({**PIPELINES["DP-drawn"], "goal": {"mode": "arrow"}})
    with pytest.raises(ValueError, match="frames"):
        Ch7bPolicy({**PIPELINES["DP-drawn"], "frames": "video"})
