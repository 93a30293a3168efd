"""Chapter-5 model parts in isolation: the EMA vector quantiser (straight-through gradient,
commitment loss, codebook moved by EMA only), the KL term, BeT's bins and offsets, and a
Diffusion Policy head that can overfit a tiny problem."""

import numpy as np
import pytest
import torch

from reap.ch5.models.bottlenecks import (
    FCBottleneck,
    VariationalBottleneck,
    VectorQuantizerEMA,
    gaussian_kl,
)
from reap.ch5.models.encoders import ConvResidualEncoder
from reap.core.nn.heads.bet import BeTHead, fit_kmeans_centres, focal_loss
from reap.core.nn.heads.diffusion import ConditionalUnet1D, DiffusionHead

pytestmark = pytest.mark.numerics


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    """One intra-op thread: on a shared 2-core machine, OpenMP threads that wait on each
    other under contention make small models tens of times slower."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def _vq(codebook, beta=0.25, decay=0.9):
    vq = VectorQuantizerEMA(
        codebook.shape[1], codebook.shape[0], codebook.shape[1], decay=decay, beta=beta, init="normal"
    )
    vq.codebook.copy_(codebook)
    vq.ema_sum.copy_(codebook)
    return vq


def _fmap(vectors):
    """(P, D) vectors -> a (1, D, 1, P) feature map (one image, P positions)."""
    return vectors.t().reshape(1, vectors.shape[1], 1, vectors.shape[0]).contiguous()


def test_vq_commitment_loss_hand_made_case():
    codebook = torch.tensor([[0.0, 0.0], [1.0, 1.0]])
    vq = _vq(codebook, beta=0.5).eval()
    e = torch.tensor([[0.1, -0.2], [0.8, 1.0], [2.0, 2.0]])
    z, loss, parts = vq(_fmap(e))
    q = torch.tensor([[0.0, 0.0], [1.0, 1.0], [1.0, 1.0]])
    # (0.01 + 0.04 + 0.04 + 0 + 1 + 1) / 6 values = 2.09 / 6, times beta
    assert parts["vq_commit"].item() == pytest.approx(2.09 / 6, rel=1e-6)
    assert loss.item() == pytest.approx(0.5 * 2.09 / 6, rel=1e-6)
    assert torch.allclose(z, _fmap(q))  # forward value is the quantised vector
    assert parts["vq_codes_used"].item() == 2


def test_vq_straight_through_gradient():
    torch.manual_seed(0)
    vq = _vq(torch.randn(8, 3), beta=0.0).train()
    e = torch.randn(1, 3, 2, 5, requires_grad=True)
    z, loss, _ = vq(e)
    w = torch.randn_like(z)
    (z * w).sum().backward()
    assert torch.allclose(e.grad, w)  # dz/de = identity

    vq = _vq(torch.randn(8, 3), beta=1.0).eval()
    e = torch.randn(1, 3, 2, 5, requires_grad=True)
    z, loss, _ = vq(e)
    loss.backward()  # commitment gradient moves e toward sg[q]: 2 (e - q) / n
    assert torch.allclose(e.grad, 2 * (e - z).detach() / e.numel(), atol=1e-6)


def test_vq_gradient_reaches_encoder_and_codebook_is_no_parameter():
    torch.manual_seed(0)
    enc = ConvResidualEncoder()
    vq = VectorQuantizerEMA(10, 128, 10).train()
    assert list(vq.parameters()) == [] and not vq.codebook.requires_grad
    z, loss, _ = vq(enc(torch.rand(2, 3, 56, 84)))
    (z.pow(2).sum() + loss).backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in enc.parameters() if p.ndim > 1)
    assert vq.codebook.grad is None
    # an optimiser step changes the encoder, never the codebook
    opt = torch.optim.SGD(list(enc.parameters()) + list(vq.parameters()), lr=0.1)
    before = vq.codebook.clone()
    opt.step()
    assert torch.equal(before, vq.codebook)


def test_vq_ema_moves_codes_toward_assigned_vectors_only_in_training():
    codebook = torch.tensor([[0.0, 0.0], [5.0, 5.0], [-5.0, 5.0]])
    vq = _vq(codebook.clone(), decay=0.9)
    e = torch.tensor([[0.9, 1.1], [1.1, 0.9], [1.0, 1.0], [4.0, 4.0]])
    vq.eval()
    vq(_fmap(e))
    assert torch.equal(vq.codebook, codebook)  # no update outside training
    vq.train()
    for _ in range(1, 40):
        prev = vq.codebook.clone()
        vq(_fmap(e))
        d_prev = (prev[0] - torch.tensor([1.0, 1.0])).norm()
        d_now = (vq.codebook[0] - torch.tensor([1.0, 1.0])).norm()
        assert d_now < d_prev
    assert torch.allclose(vq.codebook[0], torch.tensor([1.0, 1.0]), atol=0.05)
    assert torch.allclose(vq.codebook[1], torch.tensor([4.0, 4.0]), atol=0.05)
    assert torch.allclose(vq.codebook[2], codebook[2], atol=1e-2)  # never assigned: stays put
    # first EMA step by hand: N0 = 0.9*1 + 0.1*3, m0 = 0.9*0 + 0.1*(3, 3)
    vq = _vq(codebook.clone(), decay=0.9).train()
    vq(_fmap(e))
    n = torch.tensor([1.2, 1.0, 0.9])
    smoothed = (n + 1e-5) / (n.sum() + 3e-5) * n.sum()
    assert torch.allclose(vq.codebook[0], torch.tensor([0.3, 0.3]) / smoothed[0], atol=1e-5)


def test_vq_data_init_is_seeded_and_uses_encoder_vectors():
    x = torch.randn(2, 10, 14, 21)
    a, b = VectorQuantizerEMA(10, 128, 10, seed=1).train(), VectorQuantizerEMA(10, 128, 10, seed=1).train()
    assert not bool(a.initialised)
    a(x), b(x)
    assert bool(a.initialised) and torch.equal(a.codebook, b.codebook)
    flat = x.permute(0, 2, 3, 1).reshape(-1, 10)
    c = VectorQuantizerEMA(10, 128, 10, seed=1).train()
    c._init_from_data(flat)
    gap = (c.codebook[:, None, :] - flat[None, :, :]).abs().amax(-1).min(1).values
    assert torch.equal(gap, torch.zeros(128))  # every code is one of the encoder's vectors


def test_kl_term_equals_closed_form():
    torch.manual_seed(0)
    vb = VariationalBottleneck(4, kl_weight=0.1).train()
    x = torch.randn(3, 4, 5, 6)
    z, loss, parts = vb(x)
    mu, logvar = vb.stats(x).chunk(2, dim=1)
    ref = torch.distributions.kl_divergence(
        torch.distributions.Normal(mu, torch.exp(0.5 * logvar)), torch.distributions.Normal(0.0, 1.0)
    )
    expect = ref.flatten(1).sum(1).mean()
    assert parts["kl"].item() == pytest.approx(expect.item(), rel=1e-5)
    assert loss.item() == pytest.approx(0.1 * expect.item(), rel=1e-5)
    assert gaussian_kl(torch.zeros(2, 3), torch.zeros(2, 3)).abs().max() == 0
    assert z.shape == mu.shape and not torch.equal(z, mu)  # sampled in training
    vb.eval()
    assert torch.equal(vb(x)[0], mu)  # the mean at inference


def test_fc_bottleneck_keeps_shape_and_has_no_loss():
    fc = FCBottleneck(10)
    z, loss, parts = fc(torch.randn(2, 10, 14, 21))
    assert z.shape == (2, 10, 14, 21) and loss.item() == 0 and parts == {}


def test_bet_bins_and_offsets_reconstruct_actions():
    rng = np.random.default_rng(0)
    actions = rng.normal(size=(500, 5)).astype(np.float32)
    head = BeTHead(16, 5, n_bins=12, window=2, n_layer=1, n_head=2, n_embd=16, seed=0)
    head.fit_bins(actions)
    assert np.allclose(head.bin_centres.numpy(), fit_kmeans_centres(actions, 12, seed=0))  # seeded
    a = torch.from_numpy(actions[:40]).view(4, 10, 5)
    idx, off = head.encode_actions(a)
    assert idx.shape == (4, 10) and off.shape == (4, 10, 5)
    assert torch.allclose(head.decode_actions(idx, off), a, atol=1e-6)
    # the bin is the nearest centre, so no other centre is closer than the offset
    d = torch.cdist(a.view(-1, 5), head.bin_centres)
    assert torch.allclose(d.min(1).values, off.view(-1, 5).norm(dim=1), atol=1e-5)


def test_bet_loss_parts_and_focal_reduces_to_cross_entropy():
    torch.manual_seed(0)
    logits, target = torch.randn(7, 4), torch.randint(0, 4, (7,))
    assert focal_loss(logits, target, 0.0).item() == pytest.approx(
        torch.nn.functional.cross_entropy(logits, target).item(), rel=1e-6
    )
    assert focal_loss(logits, target, 2.0) < focal_loss(logits, target, 0.0)
    head = BeTHead(16, 5, n_bins=4, window=3, n_layer=1, n_head=2, n_embd=16, offset_loss_scale=2.0)
    head.fit_bins(np.random.default_rng(0).normal(size=(100, 5)))
    total, parts = head.loss(torch.randn(2, 3, 16), torch.randn(2, 3, 5))
    expect = parts["bet_class"].item() + 2.0 * parts["bet_offset"].item()
    assert total.item() == pytest.approx(expect, rel=1e-5)


def test_bet_transformer_is_causal():
    torch.manual_seed(0)
    head = BeTHead(8, 5, n_bins=4, window=4, n_layer=2, n_head=2, n_embd=16).eval()
    x = torch.randn(1, 4, 8)
    y = x.clone()
    y[:, 3] += 1.0
    out_x, out_y = head.gpt(x), head.gpt(y)
    assert torch.allclose(out_x[:, :3], out_y[:, :3], atol=1e-6)
    assert not torch.allclose(out_x[:, 3], out_y[:, 3])


def test_film_unet_shapes_and_conditioning():
    torch.manual_seed(0)
    net = ConditionalUnet1D(5, global_cond_dim=12, step_embed_dim=16, down_dims=(16, 32, 64), n_groups=4)
    x, t = torch.randn(3, 16, 5), torch.tensor([0, 5, 9])
    out = net(x, t, torch.randn(3, 12))
    assert out.shape == (3, 16, 5)
    assert not torch.allclose(out, net(x, t, torch.randn(3, 12)))  # the condition matters
    assert net(x, 4, torch.zeros(3, 12)).shape == (3, 16, 5)  # a scalar timestep broadcasts


def _fixed_draw_loss(head, emb, actions):
    """Loss on the same timesteps and noise every time, so two values can be compared."""
    with torch.random.fork_rng(), torch.no_grad():
        torch.manual_seed(123)
        return float(np.mean([head.loss(emb, actions)[0].item() for _ in range(8)]))


@pytest.mark.parametrize("prediction_type", ["epsilon", "sample", "v_prediction"])
def test_diffusion_head_overfits_a_tiny_problem(prediction_type):
    torch.manual_seed(0)
    head = DiffusionHead(
        12, 5, obs_feature_dim=8, down_dims=(32, 64), step_embed_dim=16, n_groups=8, num_train_timesteps=20,
        prediction_type=prediction_type,
    )  # fmt: skip
    emb = torch.randn(4, 2, 12)
    ramp = torch.linspace(0, 1, 16)[None, :, None]  # smooth chunks, like real action windows
    actions = (torch.randn(4, 1, 5) + ramp * torch.randn(4, 1, 5)).clamp(-2, 2)
    opt = torch.optim.Adam(head.parameters(), lr=3e-3)
    before = _fixed_draw_loss(head, emb, actions)
    for _ in range(100):
        opt.zero_grad()
        loss, parts = head.loss(emb, actions)
        loss.backward()
        opt.step()
    assert set(parts) == {"dp_denoise_mse"}
    assert _fixed_draw_loss(head, emb, actions) < 0.85 * before
    head.eval()
    with torch.no_grad():
        out = head.predict(emb, torch.Generator().manual_seed(0))
        again = head.predict(emb, torch.Generator().manual_seed(0))
    assert out.shape == (4, 8, 5) and torch.equal(out, again)


def test_diffusion_head_uses_diffusers_ddpm_schedule():
    from diffusers import DDPMScheduler

    head = DiffusionHead(
        12, 5, down_dims=(16, 32), step_embed_dim=16, n_groups=4, num_train_timesteps=50, num_inference_steps=10
    )
    assert isinstance(head.scheduler, DDPMScheduler)
    assert head.scheduler.config.num_train_timesteps == 50
    assert head.scheduler.config.beta_schedule == "squaredcos_cap_v2"
    assert head.scheduler.config.prediction_type == "epsilon"
    head.scheduler.set_timesteps(head.num_inference_steps)
    assert len(head.scheduler.timesteps) == 10
