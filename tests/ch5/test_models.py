"""Chapter-5 policies as composed by the builder: shapes, gradient routing, determinism,
parameter counts, spec validation and the checkpoint round trip, for all eight variants."""

import numpy as np
import pytest
import torch

from reap.ch5.models import (
    DEFAULT_VARIANTS,
    RolloutAgent,
    build_policy,
    count_parameters,
    load_policy,
    resolve_spec,
    save_checkpoint,
    variant_spec,
)

VARIANTS = list(DEFAULT_VARIANTS)
EXPECTED = {  # (obs frames, actions per window, actions per act() call, embedding size)
    "VanillaBeT": (3, 3, 1, 512),
    "ConvBeT": (3, 3, 1, 2940),
    "ConvVQBeT": (3, 3, 1, 2940),
    "ConvDP": (2, 16, 8, 2940),
    "ConvVQDP": (2, 16, 8, 2940),
    "ConvDense": (1, 1, 1, 2940),
    "ConvVEDense": (1, 1, 1, 2940),
    "ConvVQDense": (1, 1, 1, 2940),
}
FAST_DP = {"head": {"num_inference_steps": 10}}

pytestmark = pytest.mark.numerics


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    """One intra-op thread: on a shared 2-core machine, OpenMP threads that wait on each
    other under contention make small models tens of times slower."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="module")
def train_actions():
    return np.random.default_rng(0).normal(size=(600, 5)).astype(np.float32)


def _policy(name, actions, seed=0, overrides=None):
    over = {"seed": seed, **(FAST_DP if "DP" in name else {}), **(overrides or {})}
    return build_policy(variant_spec(name, over), fit_actions=actions)


def _batch(policy, b=3, seed=0):
    g = torch.Generator().manual_seed(seed)
    return {
        "obs": torch.rand((b, policy.obs_horizon, 3, 56, 84), generator=g),
        "proprio": torch.rand((b, policy.obs_horizon, policy.proprio_dim), generator=g),
        "actions": torch.randn((b, policy.action_horizon, 5), generator=g),
    }


def P(frames):
    """Proprioceptive features for each frame of a history (one frame: CHW or HWC)."""
    n = 1 if np.ndim(frames) == 3 else len(frames)
    return np.random.default_rng(n).random((n, 4)).astype(np.float32)


def test_table_5_1_variants_are_the_eight_combinations():
    combos = {(s["encoder"], s["bottleneck"], s["head"]) for s in DEFAULT_VARIANTS.values()}
    assert len(DEFAULT_VARIANTS) == len(combos) == 8
    assert DEFAULT_VARIANTS["VanillaBeT"]["encoder"] == "resnet18_frozen"
    assert all(s["encoder"] == "conv_residual" for n, s in DEFAULT_VARIANTS.items() if n != "VanillaBeT")


@pytest.mark.parametrize("name", VARIANTS)
def test_shapes_loss_act_embed(name, train_actions):
    p = _policy(name, train_actions)
    t_obs, t_act, k, dim = EXPECTED[name]
    assert (p.obs_horizon, p.action_horizon, p.exec_horizon, p.embedding_dim) == (t_obs, t_act, k, dim)
    p.train()
    total, parts = p.loss(_batch(p))
    assert total.ndim == 0 and torch.isfinite(total)
    assert {"total", "head", "bottleneck"} <= set(parts) and all(np.isfinite(v) for v in parts.values())
    frames = np.random.default_rng(1).random((t_obs, 3, 56, 84)).astype(np.float32)
    a = p.act(frames, proprio=P(frames))
    assert a.shape == (k, 5) and a.dtype == np.float32 and np.isfinite(a).all()
    assert p.training  # act() restores the mode it found
    # uint8 HWC frames and a one-frame history (episode start) are accepted as well
    first = (np.random.default_rng(2).random((56, 84, 3)) * 255).astype(np.uint8)
    assert p.act(first, proprio=P(first)).shape == (k, 5)
    e = p.embed(torch.rand(4, 3, 56, 84))
    assert e.shape == (4, dim)
    with pytest.raises(ValueError):
        p.loss({"obs": torch.rand(2, t_obs + 1, 3, 56, 84), "actions": torch.randn(2, t_act, 5)})


@pytest.mark.parametrize("name", VARIANTS)
def test_gradients_reach_trainable_encoder_not_frozen_resnet(name, train_actions):
    p = _policy(name, train_actions).train()
    total, _ = p.loss(_batch(p))
    total.backward()
    enc = list(p.encoder.parameters())
    if name == "VanillaBeT":
        assert all(not q.requires_grad and q.grad is None for q in enc)
        assert not p.encoder.net.training  # BatchNorm statistics stay frozen in train mode
        assert count_parameters(p)["trainable"] < count_parameters(p)["total"]
    else:
        assert all(q.requires_grad for q in enc)
        assert all(q.grad is not None and q.grad.abs().sum() > 0 for q in enc if q.ndim > 1)
    head = [q for q in p.head.parameters() if q.grad is not None]
    assert head and any(q.grad.abs().sum() > 0 for q in head)


def test_frozen_resnet_is_unchanged_by_training(train_actions):
    p = _policy("VanillaBeT", train_actions).train()
    before = {k: v.clone() for k, v in p.encoder.state_dict().items()}
    opt = torch.optim.Adam(p.parameters(), lr=1e-2)  # even if handed every parameter
    for _ in range(2):
        opt.zero_grad()
        p.loss(_batch(p))[0].backward()
        opt.step()
    after = p.encoder.state_dict()
    assert all(torch.equal(before[k], after[k]) for k in before)


def test_cached_features_give_the_same_loss_for_the_frozen_encoder(train_actions):
    p = _policy("VanillaBeT", train_actions).eval()
    batch = _batch(p)
    b, t = batch["obs"].shape[:2]
    feats = p.precompute_features(batch["obs"].flatten(0, 1), batch_size=4)
    cached = {"features": feats.view(b, t, *feats.shape[1:]), "proprio": batch["proprio"], "actions": batch["actions"]}
    # Features cached 4 frames at a time against ResNet18 run on all 9 frames at once: oneDNN
    # and ATen pick convolution kernels by CPU and batch shape, so the losses agree only to the
    # last float32 bits (up to ~2e-7 relative with AVX2 and with SSE4.1 kernels). rel=1e-5 is
    # ~80 ulp; abs covers the bottleneck part, which is exactly 0 here.
    assert p.loss(cached)[1] == pytest.approx(p.loss(batch)[1], rel=1e-5, abs=1e-6)
    conv = _policy("ConvVQDense", train_actions)
    with pytest.raises(TypeError):
        conv.precompute_features(torch.rand(2, 3, 56, 84))


def test_resnet_weights_from_local_file_only(tmp_path, train_actions):
    import torchvision

    p = _policy("VanillaBeT", train_actions)
    assert p.encoder.pretrained is False and p.tags()["encoder_pretrained"] == "false"
    torch.manual_seed(123)
    ref = torchvision.models.resnet18(weights=None)
    path = tmp_path / "resnet18.pt"
    torch.save(ref.state_dict(), path)
    spec = variant_spec("VanillaBeT", {"resnet18_weights": str(path)})
    q = build_policy(spec, fit_actions=train_actions)
    assert q.encoder.pretrained is True and q.tags()["encoder_pretrained"] == "true"
    assert torch.equal(q.encoder.net[0].weight, ref.conv1.weight)
    with pytest.raises(FileNotFoundError):
        build_policy(variant_spec("VanillaBeT", {"resnet18_weights": str(tmp_path / "missing.pt")}))
    assert _policy("ConvDense", None).tags()["encoder_pretrained"] == "n/a"


def test_conv_vq_dense_size_matches_thesis(train_actions):
    p = _policy("ConvVQDense", train_actions)
    n = count_parameters(p)
    assert 1.0e6 <= n["total"] <= 1.4e6
    assert n["codebook"] == 128 * 10
    assert p.bottleneck.codebook.shape == (128, 10)
    fmap = p.encoder(torch.rand(2, 3, 56, 84))
    assert fmap.shape == (2, 10, 14, 21)  # 10 x 14 x 21 = 2,940
    widths = [m.out_features for m in p.head.net if isinstance(m, torch.nn.Linear)]
    assert widths == [360, 360, 5]


@pytest.mark.parametrize("name", ["ConvVQDense", "ConvVQBeT", "ConvVQDP", "ConvVEDense"])
def test_same_seed_same_outputs(name, train_actions):
    a, b = _policy(name, train_actions, seed=3), _policy(name, train_actions, seed=3)
    sa, sb = a.state_dict(), b.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    frames = np.random.default_rng(5).random((a.obs_horizon, 3, 56, 84)).astype(np.float32)
    g1, g2 = torch.Generator().manual_seed(9), torch.Generator().manual_seed(9)
    assert np.array_equal(a.act(frames, g1, proprio=P(frames)), b.act(frames, g2, proprio=P(frames)))
    # and training steps from the same state give the same losses and weights
    for p in (a, b):
        torch.manual_seed(0)
        opt = torch.optim.Adam(p.trainable_parameters(), 1e-3)
        for i in range(2):
            opt.zero_grad()
            p._last = p.loss(_batch(p, seed=i))
            p._last[0].backward()
            opt.step()
    assert a._last[1] == b._last[1]
    sa, sb = a.state_dict(), b.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    sc, s0 = _policy(name, train_actions, seed=4).state_dict(), _policy(name, train_actions).state_dict()
    assert any(not torch.equal(sc[k], s0[k]) for k in sc)  # another seed, other weights


def test_sampling_heads_are_seeded(train_actions):
    p = _policy("ConvVQDP", train_actions)
    frames = np.random.default_rng(5).random((2, 3, 56, 84)).astype(np.float32)
    x = p.act(frames, torch.Generator().manual_seed(1), proprio=P(frames))
    assert np.array_equal(x, p.act(frames, torch.Generator().manual_seed(1), proprio=P(frames)))
    assert not np.array_equal(x, p.act(frames, torch.Generator().manual_seed(2), proprio=P(frames)))
    p.reset_rng()
    y = p.act(frames, proprio=P(frames))
    p.reset_rng()
    assert np.array_equal(y, p.act(frames, proprio=P(frames)))


def test_rollout_agent_replans_every_exec_horizon(train_actions):
    p = _policy("ConvDP", train_actions)
    calls = []
    real = p.act
    p.act = lambda h, g=None, proprio=None: calls.append((len(h), len(proprio))) or real(h, g, proprio=proprio)
    agent = RolloutAgent(p, seed=0)
    obs = {
        "rgb": np.zeros((56, 84, 3), np.uint8),
        "ee_pos": np.array([0.4, 0.0, 0.28], np.float32),
        "ee_yaw": np.zeros(1, np.float32),
        "grip": np.ones(1, np.float32),
    }
    out = [agent.step(obs) for _ in range(17)]
    calls = [n for n, m in calls if n == m]  # the proprioception matches the frames
    assert len(calls) == 3 and calls[0] == 1 and calls[1] == 2 and all(o.shape == (5,) for o in out)


def test_action_stats_undone_by_act(train_actions):
    p = _policy("ConvDense", train_actions)
    frames = np.random.default_rng(0).random((1, 3, 56, 84)).astype(np.float32)
    raw = p.act(frames, proprio=P(frames))
    mean, std = np.arange(5, dtype=np.float32), np.full(5, 2.0, np.float32)
    p.set_action_stats(mean, std)
    np.testing.assert_allclose(p.act(frames, proprio=P(frames)), raw * std + mean, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("name", ["ConvVQBeT", "ConvVQDP", "VanillaBeT"])
def test_checkpoint_round_trip(name, tmp_path, train_actions):
    p = _policy(name, train_actions).train()
    p.set_action_stats(np.ones(5), np.full(5, 0.5))
    p.loss(_batch(p))  # initialises and moves the VQ codebook
    path = tmp_path / "model.pt"
    save_checkpoint(path, p, meta={"seed": 0})
    q = load_policy(path)
    assert not q.training and q.spec == p.spec and q.tags() == p.tags()
    frames = np.random.default_rng(0).random((p.obs_horizon, 3, 56, 84)).astype(np.float32)
    g1, g2 = torch.Generator().manual_seed(0), torch.Generator().manual_seed(0)
    np.testing.assert_array_equal(p.eval().act(frames, g1, proprio=P(frames)), q.act(frames, g2, proprio=P(frames)))


def test_spec_validation():
    with pytest.raises(ValueError, match="unknown spec keys"):
        resolve_spec({"encoder": "conv_residual", "bottleneck": "vq", "head": "dense", "sed": 1})
    with pytest.raises(ValueError, match="unknown bottleneck"):
        resolve_spec({"encoder": "conv_residual", "bottleneck": {"type": "vq", "decai": 0.9}, "head": "dense"})
    with pytest.raises(ValueError, match="head type"):
        resolve_spec({"encoder": "conv_residual", "bottleneck": "vq", "head": "lstm"})
    s = variant_spec("ConvVQDense", {"bottleneck": {"decay": 0.95}})
    assert s["bottleneck"]["decay"] == 0.95 and s["bottleneck"]["codebook_size"] == 128
    assert resolve_spec(s) == s  # resolving is idempotent
    with pytest.raises(RuntimeError, match="not fitted"):
        p = build_policy(variant_spec("ConvBeT"))
        p.loss(_batch(p))
