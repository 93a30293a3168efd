"""The RepL module: Sinkhorn's marginals, MESH's entropy, gradients to every parameter."""

from __future__ import annotations

import pytest
import torch

from reap.core.nn.repl import SHIFT_INVARIANT, RePLModule, mesh, plan_entropy, sinkhorn

pytestmark = pytest.mark.numerics


def _problem(seed: int = 0, batch: int = 3, m: int = 36, n: int = 4):
    g = torch.Generator().manual_seed(seed)
    cost = torch.randn(batch, m, n, generator=g)
    a = torch.softmax(torch.randn(batch, m, generator=g), dim=1)
    b = torch.softmax(torch.randn(batch, n, generator=g), dim=1)
    return cost, a, b


def test_sinkhorn_matches_both_marginals():
    cost, a, b = _problem()
    plan, _, _ = sinkhorn(cost, a, b, iters=200)
    torch.testing.assert_close(plan.sum(dim=2), a, atol=1e-5, rtol=0)
    torch.testing.assert_close(plan.sum(dim=1), b, atol=1e-5, rtol=0)
    assert (plan >= 0).all()


def test_mesh_lowers_the_entropy_of_the_plan_and_keeps_the_marginals():
    cost, a, b = _problem(1)
    cost = 0.1 * cost  # near-uniform costs: the plain Sinkhorn plan is spread out
    plain, _, _ = sinkhorn(cost, a, b, iters=50)
    sharp = mesh(cost, a, b, steps=8, lr=1.0, sinkhorn_iters=50, generator=torch.Generator().manual_seed(0))
    assert (plan_entropy(sharp) < plan_entropy(plain)).all()
    torch.testing.assert_close(sharp.sum(dim=1), b, atol=1e-4, rtol=0)


def test_mesh_noise_breaks_ties_between_identical_slots():
    cost, a, b = _problem(2, n=4)
    tied = cost[:, :, :1].expand(-1, -1, 4).contiguous()  # four slots with the same costs
    plain, _, _ = sinkhorn(tied, a, b.new_full(b.shape, 0.25), iters=50)
    sharp = mesh(tied, a, b.new_full(b.shape, 0.25), steps=8, generator=torch.Generator().manual_seed(0))
    assert torch.allclose(plain[..., 0], plain[..., 1])  # Sinkhorn alone cannot tell them apart
    assert not torch.allclose(sharp[..., 0], sharp[..., 1], atol=1e-4)


def test_the_module_gives_slot_embeddings_and_a_plan_and_its_gradients_reach_every_parameter():
    torch.manual_seed(0)
    repl = RePLModule(image_size=42, layers=2, slots=4)
    repl.generator = torch.Generator().manual_seed(0)
    images = torch.rand(2, 3, 42, 42)
    emb, plan, grid = repl.encode(images)
    assert emb.shape == (2, 4 * (64 + 2)) and grid == (6, 6) and plan.shape == (2, 36, 4)
    torch.testing.assert_close(plan.sum(dim=(1, 2)), torch.ones(2), atol=1e-3, rtol=0)
    (emb**2).sum().backward()
    silent = [
        n
        for n, p in repl.named_parameters()
        if n not in SHIFT_INVARIANT and (p.grad is None or not torch.any(p.grad != 0))
    ]
    assert not silent, f"no gradient reaches {silent}"


def test_the_same_seed_gives_the_same_embedding():
    outs = []
    for _ in range(2):
        torch.manual_seed(3)
        repl = RePLModule(image_size=28, layers=1).eval()
        repl.generator = torch.Generator().manual_seed(5)
        outs.append(repl(torch.rand(1, 3, 28, 28, generator=torch.Generator().manual_seed(1))))
    torch.testing.assert_close(outs[0], outs[1], rtol=0, atol=0)


def _slot_means_by_hand(slot_features: str):
    """A module's slot embedding next to the plan-weighted means of z_0 and of z_L."""
    torch.manual_seed(4)
    repl = RePLModule(image_size=28, layers=2, slots=2, slot_features=slot_features).eval()
    repl.generator = torch.Generator().manual_seed(0)
    seen = {}
    repl.patches.register_forward_hook(lambda m, i, o: seen.__setitem__("z0", o))
    repl.mixer[-1].register_forward_hook(lambda m, i, o: seen.__setitem__("zL", o))
    emb, plan, _ = repl.encode(torch.rand(2, 3, 28, 28, generator=torch.Generator().manual_seed(1)))
    weights = plan / plan.sum(dim=1, keepdim=True)
    means = {k: torch.einsum("bmn,bmd->bnd", weights, v.flatten(2).transpose(1, 2)) for k, v in seen.items()}
    return emb.view(2, 2, -1)[..., : repl.dim], means


def test_eq_7_8_averages_the_initial_or_the_deep_patch_embeddings_as_configured():
    emb, means = _slot_means_by_hand("initial")
    torch.testing.assert_close(emb, means["z0"])
    emb, means = _slot_means_by_hand("deep")
    torch.testing.assert_close(emb, means["zL"])
    assert not torch.allclose(means["z0"], means["zL"], atol=1e-3)


def test_an_unknown_slot_feature_names_the_choices():
    with pytest.raises(ValueError, match=r"slot_features must be one of \('initial', 'deep'\)"):
        RePLModule(image_size=28, slot_features="mixed")


def _attend(**kw):
    torch.manual_seed(6)
    repl = RePLModule(image_size=28, layers=1, slots=3, **kw).eval()
    repl.generator = torch.Generator().manual_seed(0)
    with torch.no_grad():
        return repl, repl.attend(torch.rand(2, 3, 28, 28, generator=torch.Generator().manual_seed(2)))


def test_uniform_marginals_replace_the_learned_ones_when_asked():
    _, learned = _attend()
    assert not torch.allclose(learned.marginal, torch.full_like(learned.marginal, 1 / 16))
    _, uniform = _attend(uniform_patch_marginal=True, uniform_slot_marginal=True)
    torch.testing.assert_close(uniform.marginal, torch.full_like(uniform.marginal, 1 / 16))
    torch.testing.assert_close(uniform.plan.sum(dim=1), torch.full((2, 3), 1 / 3), atol=1e-4, rtol=0)


def test_a_slot_cannot_weigh_a_patch_more_than_its_marginal_over_the_slots():
    # Row m of the plan sums to a_m and column n to b_n, so slot n's weight on patch m is at
    # most a_m / b_n: the bound the localisation probe's slot shares are read against.
    _, att = _attend(sinkhorn_iters=50)
    b = att.plan.sum(dim=1, keepdim=True)
    assert (att.weights <= att.marginal.unsqueeze(-1) / b + 1e-4).all()


def test_more_sinkhorn_iterations_match_the_patch_marginal_more_closely():
    gaps = []
    for iters in (1, 50):
        _, att = _attend(sinkhorn_iters=iters, mesh_steps=0)
        gaps.append(float((att.plan.sum(dim=2) - att.marginal).abs().max()))
    assert gaps[1] < gaps[0] and gaps[1] < 1e-4


def test_without_slot_coordinates_the_embedding_is_the_patch_features_alone():
    repl, att = _attend(slot_coordinates=False)
    assert att.slots.shape == (2, 3, 64) and repl.out_features == 3 * 64
    _, with_coordinates = _attend()
    torch.testing.assert_close(att.slots, with_coordinates.slots[..., :64])
