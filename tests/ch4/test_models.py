"""Shapes, losses, gradient routing per training stage, and the Policy / checkpoint contract."""

import os

import numpy as np
import pytest
import torch

from reap.ch4 import loops
from reap.ch4.models.conv_vae import ConvDecoder, ConvEncoder, vae_loss
from reap.ch4.models.vae_bc import (
    VAEBC,
    ModelConfig,
    Policy,
    action_stats,
    bc_loss,
    count_parameters,
    load_checkpoint,
    load_policy,
    save_checkpoint,
)
from reap.core.train import Recipe, fit

pytestmark = pytest.mark.numerics


def _model(seed=0, **kw):
    torch.manual_seed(seed)
    return VAEBC(ModelConfig(**kw))


def _snapshot(module):
    return [p.detach().clone() for p in module.parameters()]


def _changed(before, module):
    return any(not torch.equal(b, p) for b, p in zip(before, module.parameters()))


@pytest.mark.parametrize("channels", [(16, 32, 64, 64), (8, 16), (4, 8, 8, 8, 8)])
def test_vae_shapes_reconstruct_exact_image_size(channels):
    m = _model(channels=channels, latent_dim=12)
    x = torch.rand(5, 1, 61, 89)
    recon, mu, logvar = m.forward_vae(x)
    assert recon.shape == x.shape
    assert mu.shape == logvar.shape == (5, 12)
    assert float(recon.detach().min()) >= 0.0 and float(recon.detach().max()) <= 1.0
    assert m(x).shape == (5, 8)


def test_encoder_decoder_standalone_shapes():
    enc, dec = ConvEncoder(latent_dim=7), ConvDecoder(latent_dim=7)
    mu, logvar = enc(torch.zeros(2, 1, 61, 89))
    assert mu.shape == (2, 7)
    assert dec(mu).shape == (2, 1, 61, 89)


def test_vae_loss_terms():
    x = torch.rand(4, 1, 61, 89)
    recon = torch.rand(4, 1, 61, 89)
    zeros = torch.zeros(4, 3)
    loss, rec, kl = vae_loss(x, recon, zeros, zeros, kl_weight=5.0)
    expected = ((recon - x) ** 2).sum() / 4
    assert torch.allclose(rec, expected)
    assert float(kl) == 0.0  # N(0, I) has no divergence from the prior
    mu = torch.ones(4, 3)
    loss, rec, kl = vae_loss(x, recon, mu, zeros, kl_weight=2.0)
    assert torch.allclose(kl, torch.tensor(1.5))  # 0.5 * sum(mu^2) per image
    assert torch.allclose(loss, rec + 2.0 * kl)


def test_bc_loss_sums_dims_means_samples():
    pred = torch.zeros(2, 8)
    target = torch.ones(2, 8)
    assert float(bc_loss(pred, target)) == 8.0


def test_joint_stage_gradient_reaches_encoder_not_decoder():
    m = _model()
    x = torch.rand(6, 1, 61, 89)
    a = torch.randn(6, 8)
    bc_loss(m(x), a).backward()
    conv0 = m.encoder.conv[0].weight.grad
    assert conv0 is not None and float(conv0.abs().sum()) > 0
    assert float(m.encoder.mu.weight.grad.abs().sum()) > 0
    # u = g_mu(o): the log-variance branch and the decoder take no part in L_BC
    assert m.encoder.logvar.weight.grad is None
    assert all(p.grad is None for p in m.decoder.parameters())

    m.zero_grad(set_to_none=True)
    enc, dec, head = _snapshot(m.encoder), _snapshot(m.decoder), _snapshot(m.head)
    loader = loops.make_loader((x, a), 3, torch.Generator().manual_seed(0))
    fit(
        m,
        Recipe(epochs=1, lr=1e-3),
        loops.sized(loader),
        loops.bc_step(m),
        steps_per_epoch=2,
        params=loops.bc_parameters(m),
    )
    assert _changed(enc, m.encoder) and _changed(head, m.head)
    assert not _changed(dec, m.decoder)


def test_vae_stage_does_not_touch_head():
    m = _model()
    x = torch.rand(6, 1, 61, 89)
    enc, dec, head = _snapshot(m.encoder), _snapshot(m.decoder), _snapshot(m.head)
    loader = loops.make_loader((x,), 3, torch.Generator().manual_seed(0))
    step = loops.vae_step(m, 1.0, torch.Generator().manual_seed(1))
    out = fit(
        m, Recipe(epochs=1, lr=1e-3), loops.sized(loader), step, steps_per_epoch=2, params=loops.vae_parameters(m)
    )
    assert out.samples == 6 and np.isfinite(out.epochs[0]["train_loss"])
    assert _changed(enc, m.encoder) and _changed(dec, m.decoder)
    assert not _changed(head, m.head)
    assert all(p.grad is None for p in m.head.parameters())


def test_parameter_counts_add_up():
    m = _model()
    n = count_parameters(m)
    assert n["total"] == sum(p.numel() for p in m.parameters())
    assert n["policy"] == n["encoder"] + n["head"]
    assert n["policy"] < 1_000_000  # light enough for millisecond CPU inference


def test_action_stats_leaves_constant_dims_unscaled():
    a = np.zeros((10, 8), np.float32)
    a[:, 0] = np.arange(10)
    a[:, 7] = 0.8
    mean, std = action_stats(a)
    assert mean.dtype == std.dtype == np.float32
    assert std[7] == 1.0 and mean[7] == pytest.approx(0.8)
    assert std[0] == pytest.approx(np.arange(10).std())


def _images(n, seed=0):
    return np.random.default_rng(seed).integers(0, 256, size=(n, 61, 89, 1), dtype=np.uint8)


def test_policy_act_shape_dtype_and_denormalisation():
    m = _model()
    mean = np.linspace(-1, 1, 8).astype(np.float32)
    std = np.linspace(0.5, 2, 8).astype(np.float32)
    p = Policy(m, "depth", mean, std)
    img = _images(1)[0]
    a = p.act(img)
    assert a.shape == (8,) and a.dtype == np.float32
    with torch.no_grad():
        raw = m(torch.from_numpy(img[:, :, 0]).float().div(255).view(1, 1, 61, 89))[0].numpy()
    np.testing.assert_allclose(a, raw * std + mean, rtol=1e-6, atol=1e-6)
    assert p.obs_key == "depth"
    with pytest.raises(ValueError):
        p.act(np.zeros((61, 89), np.uint8))  # no channel axis
    with pytest.raises(TypeError):
        p.act(np.zeros((61, 89, 1), np.float32))


def test_checkpoint_round_trip_gives_identical_actions(tmp_path):
    m = _model(seed=3, latent_dim=16, hidden=(32,), channels=(8, 16, 16))
    mean = np.arange(8, dtype=np.float32)
    std = np.full(8, 0.25, np.float32)
    path = tmp_path / "out" / "model.pt"
    save_checkpoint(path, m, "gray", mean, std, meta={"variant": "v", "seed": 3})
    assert sorted(os.listdir(path.parent)) == ["model.pt"]  # no temporary file left behind
    before = Policy(m, "gray", mean, std)
    after = load_policy(path)
    assert after.obs_key == "gray"
    for img in _images(5, seed=1):
        np.testing.assert_array_equal(before.act(img), after.act(img))
    ckpt = load_checkpoint(path)
    assert ckpt["config"]["hidden"] == [32] and ckpt["meta"]["seed"] == 3
    torch.testing.assert_close(ckpt["action_mean"], torch.from_numpy(mean))


def test_load_rejects_foreign_files(tmp_path):
    path = tmp_path / "x.pt"
    torch.save({"state_dict": {}}, path)
    with pytest.raises(ValueError, match="not a reap.vae_bc checkpoint"):
        load_policy(path)
    with pytest.raises(ValueError):
        save_checkpoint(tmp_path / "y.pt", _model(), "rgb", np.zeros(8), np.ones(8))
