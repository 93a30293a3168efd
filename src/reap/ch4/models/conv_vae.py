"""A small convolutional VAE for one-channel 61x89 eye-in-hand images (thesis eq. 4.1-4.2).

It is kept deliberately light -- four stride-2 convolutions and one linear layer each way --
because the thesis reports inference under 1.5 ms on a laptop CPU.  The decoder mirrors the
encoder and picks each transposed convolution's ``output_padding`` from the encoder's
recorded feature-map sizes, so odd image sizes such as 61x89 are reconstructed exactly
without cropping or interpolation.
"""

from __future__ import annotations

import torch
from torch import nn

IMAGE_SHAPE = (1, 61, 89)


def _conv_out(size: int) -> int:
    """Spatial size after a 3x3, stride-2, padding-1 convolution."""
    return (size - 1) // 2 + 1


def feature_sizes(height: int, width: int, n_layers: int) -> list[tuple[int, int]]:
    """Feature-map sizes from the input (index 0) to the last convolution (index n_layers)."""
    sizes = [(height, width)]
    for _ in range(n_layers):
        h, w = sizes[-1]
        sizes.append((_conv_out(h), _conv_out(w)))
    return sizes


class ConvEncoder(nn.Module):
    """g(o): image -> (mu, log-variance) of a diagonal Gaussian in latent space."""

    def __init__(self, image_shape=IMAGE_SHAPE, channels=(16, 32, 64, 64), latent_dim=32):
        super().__init__()
        c_in, h, w = image_shape
        layers: list[nn.Module] = []
        for c_out in channels:
            layers += [nn.Conv2d(c_in, c_out, 3, stride=2, padding=1), nn.ReLU()]
            c_in = c_out
        self.conv = nn.Sequential(*layers)
        self.sizes = feature_sizes(h, w, len(channels))
        fh, fw = self.sizes[-1]
        flat = channels[-1] * fh * fw
        self.mu = nn.Linear(flat, latent_dim)
        self.logvar = nn.Linear(flat, latent_dim)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = self.conv(x).flatten(1)
        return self.mu(h), self.logvar(h)


class ConvDecoder(nn.Module):
    """Latent sample -> reconstructed image in [0, 1] (sigmoid output, like the inputs)."""

    def __init__(self, image_shape=IMAGE_SHAPE, channels=(16, 32, 64, 64), latent_dim=32):
        super().__init__()
        c_img, h, w = image_shape
        sizes = feature_sizes(h, w, len(channels))
        self.start_shape = (channels[-1], *sizes[-1])
        self.fc = nn.Linear(latent_dim, channels[-1] * sizes[-1][0] * sizes[-1][1])
        layers: list[nn.Module] = []
        outs = list(channels[-2::-1]) + [c_img]  # e.g. 64 -> 32 -> 16 -> 1
        c_in = channels[-1]
        for i, c_out in enumerate(outs):
            (hi, wi), (ho, wo) = sizes[-1 - i], sizes[-2 - i]
            pad = (ho - (2 * hi - 1), wo - (2 * wi - 1))
            layers.append(nn.ConvTranspose2d(c_in, c_out, 3, stride=2, padding=1, output_padding=pad))
            if i < len(outs) - 1:
                layers.append(nn.ReLU())
            c_in = c_out
        self.deconv = nn.Sequential(*layers)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        h = torch.relu(self.fc(z)).view(-1, *self.start_shape)
        return torch.sigmoid(self.deconv(h))


def reparameterise(mu: torch.Tensor, logvar: torch.Tensor, generator: torch.Generator | None = None):
    """z = mu + sigma * eps; eps from an explicit generator so training noise is reproducible."""
    # Drawn where the generator lives (the CPU), then moved: the same noise on any device.
    eps = torch.randn(mu.shape, generator=generator, dtype=mu.dtype).to(mu.device)
    return mu + torch.exp(0.5 * logvar.clamp(-20.0, 10.0)) * eps


def vae_loss(x, recon, mu, logvar, kl_weight: float = 1.0):
    """Eq. 4.1 averaged over the batch (eq. 4.2): per-image summed squared error + weighted KL.

    Both terms are sums over their own dimensions (pixels; latent units) and means over
    images, so ``kl_weight = 1`` is exactly the thesis's loss.  Returns (loss, recon, kl).
    """
    recon_term = (recon - x).pow(2).flatten(1).sum(1).mean()
    kl = (-0.5 * (1.0 + logvar - mu.pow(2) - logvar.exp())).sum(1).mean()
    return recon_term + kl_weight * kl, recon_term, kl
