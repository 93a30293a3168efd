"""The two kinds of stage, VAE (stages 1-2) and joint BC (stage 3): their batches, losses,
parameters and validation; the epochs are reap.core.train's.

Which parameters a stage may change is decided here, by what each optimiser holds:
the VAE stages optimise encoder + decoder (the head never sees a gradient), the joint
stage optimises encoder + head with L_BC only, so the BC gradient reaches the encoder
while the decoder stays as stage 2 left it.

Batch order comes from a seeded ``torch.Generator`` per stage and the reparameterisation
noise from another, so a run is a pure function of (data, spec, seed) on the CPU.
"""

from __future__ import annotations

import torch
from torch.utils.data import BatchSampler, DataLoader, RandomSampler, SequentialSampler, TensorDataset

from reap.ch4.models.conv_vae import vae_loss
from reap.ch4.models.vae_bc import VAEBC, bc_loss
from reap.core.seeding import make_generator


def make_loader(tensors: tuple[torch.Tensor, ...], batch_size: int, generator: torch.Generator | None):
    """Shuffled mini-batches (sequential when generator is None) drawn as whole index lists.

    Indexing the in-memory tensors once per batch (``batch_size=None`` with a BatchSampler)
    avoids per-sample collation, which dominates the time of a model this small.
    """
    ds = TensorDataset(*tensors)
    base = RandomSampler(ds, generator=generator) if generator is not None else SequentialSampler(ds)
    return DataLoader(ds, sampler=BatchSampler(base, batch_size, drop_last=False), batch_size=None)


def _device_of(model: VAEBC) -> torch.device:
    """Batches live on the CPU (they are small images); each goes where the model is."""
    return next(model.parameters()).device


def vae_parameters(model: VAEBC) -> list[torch.nn.Parameter]:
    return list(model.encoder.parameters()) + list(model.decoder.parameters())


def bc_parameters(model: VAEBC) -> list[torch.nn.Parameter]:
    return list(model.encoder.parameters()) + list(model.head.parameters())


def sized(loader):
    """One epoch of ``loader`` as (samples, batch) pairs, for reap.core.train.fit.  Batches
    live on the CPU (they are small images); each step takes its own to the model."""
    return lambda: ((len(batch[0]), batch) for batch in loader)


def vae_step(model: VAEBC, kl_weight: float, noise: torch.Generator):
    """The loss of one VAE batch, L_VAE, and its reconstruction and KL parts."""

    def step(batch):
        (x,) = batch
        x = x.to(_device_of(model))
        recon, mu, logvar = model.forward_vae(x, noise)
        loss, rec, kl = vae_loss(x, recon, mu, logvar, kl_weight)
        return loss, {"loss": loss.item(), "recon": rec.item(), "kl": kl.item()}

    return step


def bc_step(model: VAEBC):
    """The loss of one joint batch, L_BC through the encoder mean and the head."""

    def step(batch):
        x, a = (t.to(_device_of(model)) for t in batch)
        loss = bc_loss(model(x), a)
        return loss, {"bc_loss": loss.item()}

    return step


@torch.no_grad()
def eval_vae(model: VAEBC, images: torch.Tensor, kl_weight: float, seed: int, batch_size: int = 512) -> float:
    """L_VAE on held-out images, with the same noise every call so epochs are comparable."""
    model.eval()
    noise = make_generator(seed, 0xE7A1)
    total, n = 0.0, 0
    for (x,) in make_loader((images,), batch_size, None):
        x = x.to(_device_of(model))
        recon, mu, logvar = model.forward_vae(x, noise)
        total += x.shape[0] * vae_loss(x, recon, mu, logvar, kl_weight)[0].item()
        n += x.shape[0]
    return total / max(n, 1)


@torch.no_grad()
def eval_bc(model: VAEBC, images: torch.Tensor, actions: torch.Tensor, batch_size: int = 512) -> float:
    """L_BC (normalised actions) on held-out data."""
    model.eval()
    total, n = 0.0, 0
    for x, a in make_loader((images, actions), batch_size, None):
        x, a = x.to(_device_of(model)), a.to(_device_of(model))
        total += x.shape[0] * bc_loss(model(x), a).item()
        n += x.shape[0]
    return total / max(n, 1)
