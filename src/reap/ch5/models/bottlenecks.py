"""Bottlenecks between encoder and action decoder, all acting per spatial position.

Each module maps a feature map (N, C, h, w) to one of the same spatial size and returns
``(z, aux_loss, parts)``: the map passed on, the bottleneck's own loss term (already
weighted), and detached figures for logging.

* ``FCBottleneck`` ("none"): a 1x1 convolution, i.e. one FC layer applied at every
  position.  The thesis adds it where there is no VQ/VE "so that the architectures are
  kept identical across all variants"; it has no loss of its own.
* ``VectorQuantizerEMA`` ("vq", eq. 5.1-5.2): nearest-code quantisation of every
  position's vector, straight-through gradients, commitment loss, EMA codebook.
* ``VariationalBottleneck`` ("variational"): per-position Gaussian (mu, log-variance)
  with a KL term against N(0, I), as in a VAE encoder.

The quantiser lives in ``reap.core.nn.vq`` (chapter 6 quantises too).
"""

from __future__ import annotations

import torch
from torch import nn

from reap.core.nn.vq import VectorQuantizerEMA


class FCBottleneck(nn.Module):
    """Per-position linear map C -> C: keeps shapes equal to the VQ/VE variants."""

    def __init__(self, in_channels: int):
        super().__init__()
        self.fc = nn.Conv2d(in_channels, in_channels, 1)
        self.out_channels = in_channels

    def forward(self, x: torch.Tensor):
        return self.fc(x), x.new_zeros(()), {}


def gaussian_kl(mu: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
    """KL(N(mu, exp(logvar)) || N(0, 1)) per sample: summed over all but the batch dim."""
    kl = 0.5 * (mu.pow(2) + logvar.exp() - 1.0 - logvar)
    return kl.flatten(1).sum(1)


class VariationalBottleneck(nn.Module):
    """Per-position Gaussian latent: 1x1 conv -> (mu, logvar); sample in training, mu at eval.

    The loss term is ``kl_weight * KL`` with KL summed over every latent value (C*h*w) and
    averaged over the batch; acting from mu keeps inference deterministic, as in chapter 4.
    """

    def __init__(self, in_channels: int, latent_channels: int | None = None, kl_weight: float = 1e-4):
        super().__init__()
        c = int(latent_channels or in_channels)
        self.stats = nn.Conv2d(in_channels, 2 * c, 1)
        self.out_channels = c
        self.kl_weight = float(kl_weight)

    def forward(self, x: torch.Tensor):
        mu, logvar = self.stats(x).chunk(2, dim=1)
        logvar = logvar.clamp(-30.0, 20.0)
        z = mu + torch.randn_like(mu) * torch.exp(0.5 * logvar) if self.training else mu
        kl = gaussian_kl(mu, logvar).mean()
        return z, self.kl_weight * kl, {"kl": kl.detach()}


def build_bottleneck(cfg: dict, in_channels: int, seed: int = 0) -> nn.Module:
    """Bottleneck from a resolved bottleneck spec (see builder.resolve_spec)."""
    kind = cfg["type"]
    if kind == "none":
        return FCBottleneck(in_channels)
    if kind == "vq":
        return VectorQuantizerEMA(
            in_channels, cfg["codebook_size"], cfg["code_dim"], cfg["decay"], cfg["beta"], cfg["eps"], cfg["init"], seed
        )
    if kind == "variational":
        return VariationalBottleneck(in_channels, cfg["latent_channels"], cfg["kl_weight"])
    raise ValueError(f"unknown bottleneck type {kind!r}")
