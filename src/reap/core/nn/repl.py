"""The interpretable representation-learning (RepL) module of thesis chapter 7.1.

An image is cut into 7x7 patches, each embedded in 64 dimensions (eq. 7.1); L ConvMixer
layers, FiLM-conditioned on a ResNet18 embedding of the same image, mix them (eqs. 7.2-7.4);
a pointwise convolution turns each patch into N costs, one per slot (eq. 7.5).  MESH
(Zhang et al. 2023, "Unlocking slot attention by changing optimal transport costs") turns
the costs into a transport map S between patches and slots: a few normalised gradient
steps on the costs lower the entropy of the Sinkhorn plan (eq. 7.7), and a last Sinkhorn
pass gives S (eq. 7.6) with the learned patch marginal ``a`` (a linear map of each patch's
initial embedding) and slot marginal ``b`` (from learned slot embeddings).  Each slot's
embedding is the S-weighted mean of the patch embeddings and patch-centre coordinates
(eq. 7.8).  Which patch embedding eq. 7.8's z_patch is, the thesis leaves open:
``slot_features="initial"`` takes eq. 7.1's z_0, ``"deep"`` the FiLM-conditioned ConvMixer
output z_L that the costs are computed from (and through FiLM's shifts, the ResNet18
condition's view of the whole image).  The columns of S are the interpretation: the patches a slot draws on.

Shapes: M patches, N slots, D = 64 channels; ``cost`` and ``S`` are (B, M, N).
"""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import nn

from reap.core.nn.resnet import ResNet18Encoder

ENTROPY_FLOOR = 1e-20


def sinkhorn(cost: torch.Tensor, a: torch.Tensor, b: torch.Tensor, iters: int = 5, u=None, v=None):
    """Entropy-regularised transport plan of ``cost`` (B, M, N) with marginals a (B, M), b (B, N).

    Log-domain Sinkhorn (Cuturi 2013): alternately rescales the rows to sum to ``a`` and the
    columns to sum to ``b``; returns the plan and the dual potentials (u, v) so a later call
    can start where this one stopped.
    """
    logits = -cost
    log_a, log_b = torch.log(a.clamp_min(1e-30)), torch.log(b.clamp_min(1e-30))
    u = torch.zeros_like(a) if u is None else u
    v = torch.zeros_like(b) if v is None else v
    for _ in range(iters):
        u = log_a - torch.logsumexp(logits + v.unsqueeze(1), dim=2)
        v = log_b - torch.logsumexp(logits + u.unsqueeze(2), dim=1)
    return torch.exp(logits + u.unsqueeze(2) + v.unsqueeze(1)), u, v


def plan_entropy(plan: torch.Tensor) -> torch.Tensor:
    """Mean elementwise entropy -s log s of each plan in the batch, (B,)."""
    return torch.special.entr(plan.clamp(ENTROPY_FLOOR, 1.0)).mean(dim=(1, 2))


def mesh(
    cost: torch.Tensor,
    a: torch.Tensor,
    b: torch.Tensor,
    *,
    steps: int = 4,
    lr: float = 1.0,
    noise_std: float = 1e-3,
    sinkhorn_iters: int = 5,
    generator: torch.Generator | None = None,
):
    """MESH: the transport plan after ``steps`` entropy-lowering updates of the costs.

    C_0 = C + eps, eps ~ N(0, noise_std^2) breaks ties between identical slots (the thesis's
    N(0, 1e-6 I)); C_{t+1} = C_t - lr * grad H(S(C_t)) / ||grad H||, the gradient normalised
    per sample; then S = Sinkhorn(C_T).  The entropy gradient is taken as a constant
    step (no second-order terms), so the loss's gradient reaches ``cost`` through the
    identity of each update, as in the reference implementation.
    """
    noise = torch.randn(cost.shape, generator=generator, dtype=cost.dtype).to(cost.device)
    c_t = cost + noise_std * noise
    u = v = None
    with torch.enable_grad():
        for _ in range(steps):
            probe = c_t.detach().requires_grad_(True)
            plan, u, v = sinkhorn(probe, a.detach(), b.detach(), sinkhorn_iters, u, v)
            (grad,) = torch.autograd.grad(plan_entropy(plan).sum(), probe)
            grad = F.normalize(grad.flatten(1) + ENTROPY_FLOOR, dim=1).view_as(grad)
            c_t = c_t - lr * grad
            u, v = u.detach(), v.detach()
    plan, _, _ = sinkhorn(c_t, a, b, sinkhorn_iters, u, v)
    return plan


class FiLMConvMixerLayer(nn.Module):
    """Depthwise conv - GELU - BN, FiLM from the condition plus the residual, pointwise conv - GELU - BN."""

    def __init__(self, dim: int, cond_dim: int, kernel_size: int):
        super().__init__()
        self.depthwise = nn.Sequential(
            nn.Conv2d(dim, dim, kernel_size, groups=dim, padding="same"), nn.GELU(), nn.BatchNorm2d(dim)
        )
        self.film = nn.Linear(cond_dim, 2 * dim)
        self.pointwise = nn.Sequential(nn.Conv2d(dim, dim, 1), nn.GELU(), nn.BatchNorm2d(dim))

    def forward(self, z: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        gamma, beta = self.film(cond).unsqueeze(-1).unsqueeze(-1).chunk(2, dim=1)
        z_film = gamma * self.depthwise(z) + beta + z  # eq. 7.3
        return self.pointwise(z_film)  # eq. 7.4


# What eq. 7.8 averages per slot: the initial patch embeddings z_0 or the deep ones z_L.
SLOT_FEATURES = ("initial", "deep")


class SlotAssignment(NamedTuple):
    """What RepL computes for a batch: the slot embeddings (B, N, D + 2), the last 2 values
    being each slot's mean patch-centre (x, y) (B, N, D without them, ``slot_coordinates=False``);
    the transport map S (B, M, N); S's columns
    normalised to each slot's weights over patches (B, M, N); the learned patch marginal a
    (B, M); and the patch grid (h, w)."""

    slots: torch.Tensor
    plan: torch.Tensor
    weights: torch.Tensor
    marginal: torch.Tensor
    grid: tuple[int, int]


# Parameters that softmax's shift invariance leaves without a gradient (see RePLModule).
SHIFT_INVARIANT = ("patch_marginal.bias", "slot_marginal.bias")


class RePLModule(nn.Module):
    """Interpretable image encoder: (B, 3, H, W) in [0, 1] -> N slot embeddings of D + 2 values.

    ``forward`` returns the flat embedding (B, N * (D + 2)); ``encode`` also returns the
    transport map S (B, M, N) and the patch grid (h, w), which the slot figures draw;
    ``attend`` returns all of it per slot, with the patch marginal (``SlotAssignment``).
    """

    def __init__(
        self,
        image_size: int | tuple[int, int] = 84,
        patch_size: int = 7,
        dim: int = 64,
        layers: int = 4,
        kernel_size: int = 5,
        slots: int = 4,
        mesh_steps: int = 4,
        mesh_lr: float = 1.0,
        resnet_norm: str = "batch",
        in_channels: int = 3,
        resnet_width: int = 64,
        slot_features: str = "initial",
        sinkhorn_iters: int = 5,
        uniform_patch_marginal: bool = False,
        uniform_slot_marginal: bool = False,
        slot_coordinates: bool = True,
    ):
        super().__init__()
        height, width = (image_size, image_size) if isinstance(image_size, int) else tuple(image_size)
        if min(height, width) < patch_size:
            raise ValueError(f"RepL: image {height}x{width} is smaller than one {patch_size}-pixel patch")
        if slot_features not in SLOT_FEATURES:
            raise ValueError(f"RepL: slot_features must be one of {SLOT_FEATURES}, got {slot_features!r}")
        self.slot_features = slot_features
        self.patch_size, self.dim, self.slots = int(patch_size), int(dim), int(slots)
        self.mesh_steps, self.mesh_lr = int(mesh_steps), float(mesh_lr)
        self.sinkhorn_iters = int(sinkhorn_iters)
        # The variations the localisation probe (reap.ch7b.probe) compares; the defaults are
        # chapter 7.1's module: both marginals learned, each slot's mean coordinates appended.
        self.uniform_patch_marginal, self.uniform_slot_marginal = (
            bool(uniform_patch_marginal),
            bool(uniform_slot_marginal),
        )
        self.slot_coordinates = bool(slot_coordinates)
        self.condition = ResNet18Encoder(resnet_norm, in_channels, width=resnet_width)
        self.patches = nn.Sequential(
            nn.Conv2d(int(in_channels), dim, patch_size, stride=patch_size), nn.GELU(), nn.BatchNorm2d(dim)
        )
        self.mixer = nn.ModuleList(
            FiLMConvMixerLayer(dim, self.condition.out_features, kernel_size) for _ in range(layers)
        )
        self.to_cost = nn.Sequential(nn.Conv2d(dim, slots, 1), nn.BatchNorm2d(slots))  # eq. 7.5
        self.patch_marginal = nn.Linear(dim, 1)
        self.slot_embeddings = nn.Parameter(torch.randn(slots, dim) * 0.02)
        self.slot_marginal = nn.Linear(dim, 1)
        self.grid = (int(height) // self.patch_size, int(width) // self.patch_size)
        self.out_features = slots * (dim + (2 if self.slot_coordinates else 0))
        # Both marginals are softmaxes of a linear map, so the maps' biases shift every logit
        # alike and cancel: no gradient reaches them (SHIFT_INVARIANT).  They are kept because
        # removing them changes the seeded initialisation of every later parameter.
        self.generator: torch.Generator | None = None  # MESH's tie-breaking noise; seeded by the trainer

    def patch_coordinates(self, h: int, w: int, device) -> torch.Tensor:
        """(h*w, 2) normalised patch-centre coordinates (x, y) in [-1, 1], row-major like the patches."""
        ys = (torch.arange(h, device=device, dtype=torch.float32) + 0.5) / h * 2 - 1
        xs = (torch.arange(w, device=device, dtype=torch.float32) + 0.5) / w * 2 - 1
        yy, xx = torch.meshgrid(ys, xs, indexing="ij")
        return torch.stack([xx.flatten(), yy.flatten()], dim=1)

    def attend(self, images: torch.Tensor) -> SlotAssignment:
        """The slots of ``images`` (B, C, H, W) with the transport map and marginal behind them."""
        cond = self.condition(images)
        z0 = self.patches(images)  # (B, D, h, w), eq. 7.1
        z = z0
        for layer in self.mixer:
            z = layer(z, cond)
        cost = self.to_cost(z).flatten(2).transpose(1, 2)  # (B, M, N)
        initial = z0.flatten(2).transpose(1, 2)  # (B, M, D)
        a = torch.softmax(self.patch_marginal(initial).squeeze(-1), dim=1)  # (B, M), from z_0 as the thesis says
        if self.uniform_patch_marginal:
            a = torch.full_like(a, 1.0 / a.shape[1])
        patches = initial if self.slot_features == "initial" else z.flatten(2).transpose(1, 2)
        b = torch.softmax(self.slot_marginal(self.slot_embeddings).squeeze(-1), dim=0).expand(len(images), -1)
        if self.uniform_slot_marginal:
            b = torch.full_like(b, 1.0 / self.slots)
        plan = mesh(
            cost,
            a,
            b,
            steps=self.mesh_steps,
            lr=self.mesh_lr,
            sinkhorn_iters=self.sinkhorn_iters,
            generator=self.generator,
        )
        h, w = z0.shape[-2:]
        coordinates = self.patch_coordinates(h, w, images.device).expand(len(images), -1, -1)
        weights = plan / plan.sum(dim=1, keepdim=True).clamp_min(1e-12)  # each slot's weighted mean, eq. 7.8
        slots = torch.einsum("bmn,bmd->bnd", weights, torch.cat([patches, coordinates], -1))
        if not self.slot_coordinates:
            slots = slots[..., : self.dim]
        return SlotAssignment(slots, plan, weights, a, (int(h), int(w)))

    def encode(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, tuple[int, int]]:
        """The flat embedding (B, N * (D + 2)), the transport map S (B, M, N) and the patch grid."""
        assignment = self.attend(images)
        return assignment.slots.flatten(1), assignment.plan, assignment.grid

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.encode(images)[0]
