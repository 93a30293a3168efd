"""What the chapter-5 policies are fed and trained on: proprioception reaches every head,
the validation split covers every training mock-up, sub-sampled offsets, augmentation,
and the expert's labels in the gripper frame."""

import numpy as np
import pytest
import torch

from reap.ch5.dataset import Ch5Frames, first_demonstrations, split_by_demonstration
from reap.ch5.loops import augment_images
from reap.ch5.models import DEFAULT_VARIANTS, build_policy, variant_spec
from reap.sims.xarm.proprio import proprio_dim, proprio_features
from reap.sims.xarm.recording import subsample_offsets

pytestmark = [pytest.mark.usefixtures("one_torch_thread"), pytest.mark.numerics]

TINY = {
    "encoder": {"type": "conv_residual", "channels": [4, 2]},
    "dense": {"type": "dense", "hidden": [32, 32]},
    "bet": {"type": "bet", "n_bins": 2, "window": 2, "n_layer": 1, "n_head": 2, "n_embd": 16, "dropout": 0.0},
    "diffusion": {
        "type": "diffusion",
        "down_dims": [16, 32],
        "obs_feature_dim": 16,
        "step_embed_dim": 16,
        "num_train_timesteps": 10,
        "n_groups": 4,
        "pred_horizon": 4,
        "action_steps": 2,
    },
}
# Two states a blank camera cannot tell apart: pads shut at grasp height (next: twist) and
# lifted (next: go up).  Only z separates them.
GRASP = proprio_features([[0.40, 0.0, 0.03]], [0.0], [0.3], ["z", "yaw", "grip"])  # (1, 4)
LIFTED = proprio_features([[0.40, 0.0, 0.20]], [0.0], [0.3], ["z", "yaw", "grip"])
TWIST = np.array([0.0, 0.0, 0.0, 1.0, 1.0], np.float32)
LIFT = np.array([0.0, 0.0, 1.0, 0.0, 1.0], np.float32)


def test_proprio_features_are_z_yaw_as_sin_cos_and_opening():
    f = proprio_features([[0.4, 0.1, 0.25]], [[np.pi / 2]], [[0.5]], ["z", "yaw", "grip"])
    np.testing.assert_allclose(f, [[0.25, 1.0, 0.0, 0.5]], atol=1e-7)
    assert proprio_dim(["z", "yaw", "grip"]) == 4 and proprio_dim([]) == 0
    with pytest.raises(ValueError, match="unknown proprioceptive"):
        proprio_dim(["x"])


@pytest.mark.parametrize("name", list(DEFAULT_VARIANTS))
def test_every_variant_reads_proprioception(name):
    """With the image fixed, changing only the proprioception changes every variant's action."""
    over = {"head": {"num_inference_steps": 4}} if "DP" in name else {}
    p = build_policy(variant_spec(name, over), fit_actions=np.random.default_rng(0).normal(size=(200, 5)))
    assert p.proprio_dim == 4
    frames = np.zeros((p.obs_horizon, 3, 56, 84), np.float32)
    a = p.act(frames, torch.Generator().manual_seed(0), proprio=np.repeat(GRASP, p.obs_horizon, 0))
    b = p.act(frames, torch.Generator().manual_seed(0), proprio=np.repeat(LIFTED, p.obs_horizon, 0))
    assert not np.allclose(a, b)
    with pytest.raises(ValueError, match="proprioception"):
        p.act(frames)


def _train_blank(head: str, steps: int = 150) -> object:
    spec = {"name": f"blank-{head}", "encoder": TINY["encoder"], "bottleneck": "none", "head": TINY[head]}
    torch.manual_seed(0)
    acts = np.stack([TWIST, LIFT])
    p = build_policy(spec, fit_actions=acts)
    p.set_proprio_stats(*[np.concatenate([GRASP, LIFTED]).mean(0), np.concatenate([GRASP, LIFTED]).std(0) + 1e-3])
    opt = torch.optim.Adam(p.trainable_parameters(), 3e-3)
    T, A = p.obs_horizon, p.action_horizon
    obs = torch.zeros(2, T, 3, 56, 84)
    prop = torch.from_numpy(np.stack([np.repeat(GRASP, T, 0), np.repeat(LIFTED, T, 0)]))
    actions = torch.from_numpy(np.stack([np.repeat(TWIST[None], A, 0), np.repeat(LIFT[None], A, 0)]))
    batch = {"obs": obs.repeat(8, 1, 1, 1, 1), "proprio": prop.repeat(8, 1, 1), "actions": actions.repeat(8, 1, 1)}
    p.train()
    for _ in range(steps):
        loss, _ = p.loss(batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
    return p


@pytest.mark.parametrize("head", ["dense", "bet"])
def test_a_blank_camera_policy_separates_grasped_from_lifted(head):
    """Proprioception reaches the head: trained on blank images, it twists at grasp height and lifts above.

    (Diffusion Policy's denoiser needs far more steps than a unit test has to fit even two
    states; that its conditioning carries the proprioception is checked above, with the
    same noise for both states.)"""
    p = _train_blank(head)
    frames = np.zeros((p.obs_horizon, 3, 56, 84), np.float32)
    g = torch.Generator().manual_seed(0)
    at_grasp = p.act(frames, g, proprio=np.repeat(GRASP, p.obs_horizon, 0))[0]
    lifted = p.act(frames, g, proprio=np.repeat(LIFTED, p.obs_horizon, 0))[0]
    assert at_grasp[3] > at_grasp[2] and lifted[2] > lifted[3], (at_grasp, lifted)


def _frames_with_groups(mockups_of_demos):
    """A Ch5Frames with one 2-step trajectory per demonstration, of the given mock-ups."""
    n = len(mockups_of_demos)
    mockup = np.repeat(np.asarray(mockups_of_demos), 2)
    return Ch5Frames(
        np.zeros((2 * n, 3, 2, 2), np.uint8),
        np.zeros((2 * n, 5), np.float32),
        mockup,
        np.repeat(np.arange(n), 2),
        np.arange(0, 2 * n, 2),
        np.full(n, 2),
        np.arange(n),
        [("s", i) for i in range(n)],
    )


def test_validation_split_covers_every_training_mockup():
    data = _frames_with_groups([1, 2, 3, 4] * 5)
    for seed in range(5):
        train, val = split_by_demonstration(data, 0.1, np.random.default_rng(seed))
        assert set(data.group_mockup()[val]) == {1, 2, 3, 4}
        assert set(data.group_mockup()[train]) == {1, 2, 3, 4}
        assert val.sum() == 4 and not (train & val).any()


def test_validation_split_keeps_a_lone_demonstration_in_training():
    data = _frames_with_groups([1, 1, 1, 2])
    train, val = split_by_demonstration(data, 0.5, np.random.default_rng(0))
    assert set(data.group_mockup()[val]) == {1} and train[3]


def test_subsample_offsets_spread_over_the_stride():
    assert subsample_offsets(10, None) == list(range(10))
    assert subsample_offsets(10, 3) == [0, 4, 9] or subsample_offsets(10, 3) == [0, 5, 9]
    assert subsample_offsets(13, 1) == [0] and subsample_offsets(11, 20) == list(range(11))
    with pytest.raises(ValueError):
        subsample_offsets(10, 0)


def test_augmentation_is_seeded_shared_within_a_window_and_stays_in_range():
    x = torch.rand(4, 2, 3, 12, 16)
    x[:, 1] = x[:, 0]
    a = augment_images(x, torch.Generator().manual_seed(0), shift=2, brightness=0.3, contrast=0.3)
    b = augment_images(x, torch.Generator().manual_seed(0), shift=2, brightness=0.3, contrast=0.3)
    assert torch.equal(a, b) and a.shape == x.shape
    assert torch.equal(a[:, 0], a[:, 1])  # one draw per window
    assert not torch.equal(a, x) and a.min() >= 0 and a.max() <= 1
    assert torch.equal(augment_images(x, torch.Generator().manual_seed(0)), x)  # all off: unchanged


def test_first_demonstrations_keeps_whole_demonstrations_in_order():
    data = _frames_with_groups([1, 2, 3, 4, 1, 2])
    data.ee_pos, data.ee_yaw, data.grip = np.zeros((12, 3)), np.zeros(12), np.ones(12)
    data.actions[:, 0] = np.arange(12)
    sub = first_demonstrations(data, 4)
    assert len(sub) == 8 and sub.n_trajectories == 4 and len(sub.groups) == 4
    assert sub.actions[:, 0].tolist() == list(range(8)) and sub.starts.tolist() == [0, 2, 4, 6]
    assert sorted(set(sub.group_mockup())) == [1, 2, 3, 4]
    assert first_demonstrations(data, None) is data and first_demonstrations(data, 99) is data
    with pytest.raises(ValueError):
        first_demonstrations(data, 1)


def test_cosine_schedule_decays_to_zero_over_the_run():
    from reap.core.train import make_lr_schedule

    opt = torch.optim.Adam([torch.nn.Parameter(torch.zeros(1))], lr=1e-3)
    sched = make_lr_schedule(opt, "cosine", 10)
    lrs = []
    for _ in range(10):
        opt.step()
        sched.step()
        lrs.append(opt.param_groups[0]["lr"])
    assert lrs[0] < 1e-3 and lrs[-1] == pytest.approx(0.0, abs=1e-12) and lrs == sorted(lrs, reverse=True)
    assert make_lr_schedule(opt, "constant", 10) is None
    with pytest.raises(ValueError):
        make_lr_schedule(opt, "step", 10)
