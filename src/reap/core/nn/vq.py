"""The EMA vector quantiser (van den Oord et al. 2017, app. A.1) that chapters 5 and 6 use.

It is written here rather than taken from vector-quantize-pytorch because that library's
defaults (decay, rotation trick, init) change between releases; this one is small enough
that its behaviour is pinned by tests.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class VectorQuantizerEMA(nn.Module):
    """VQ with an exponential-moving-average codebook (van den Oord et al. 2017, app. A.1).

    Forward (per position vector e, codebook C = {b_k}):
        k* = argmin_k ||e - b_k||^2,  q = b_{k*}
        z  = e + sg[q - e]                      straight-through: dz/de = I   (fig. 5.1)
        L  = beta * mean((e - sg[q])^2)          commitment loss             (eq. 5.2)

    In training mode, after quantising with the current codebook, every code moves toward
    the mean of the vectors assigned to it (eq. 5.1, with gamma = ``decay``):
        N_k <- gamma N_k + (1 - gamma) n_k,   m_k <- gamma m_k + (1 - gamma) sum(e -> k)
        b_k  = m_k / N~_k   (N~ = Laplace-smoothed N, so a rarely used code never divides by 0)
    The codebook is a buffer, not a parameter: the optimiser never sees it, only the EMA
    moves it, and only in training mode (so validation in eval mode leaves it untouched).

    Initialisation ``init="data"`` copies randomly chosen encoder vectors of the first
    training batch into the codebook (seeded by ``seed``), so no code starts far from the
    data and dies; ``init="normal"`` keeps the N(0, 1) draw.  Counts start at one, so a
    code that goes unassigned keeps its place (b_k = m_k / N_k, both decaying alike) rather
    than being pulled toward zero at once; it only shrinks once its count nears eps.
    """

    def __init__(
        self,
        in_channels: int,
        codebook_size: int = 128,
        code_dim: int = 10,
        decay: float = 0.99,
        beta: float = 0.25,
        eps: float = 1e-5,
        init: str = "data",
        seed: int = 0,
    ):
        super().__init__()
        if not 0.0 <= decay < 1.0:
            raise ValueError(f"decay must be in [0, 1), got {decay}")
        if init not in ("data", "normal"):
            raise ValueError(f"init must be 'data' or 'normal', got {init!r}")
        self.codebook_size, self.code_dim = int(codebook_size), int(code_dim)
        self.decay, self.beta, self.eps = float(decay), float(beta), float(eps)
        self.seed = int(seed)
        # Only needed when the encoder's channel count differs from the code size.
        self.proj = nn.Identity() if in_channels == code_dim else nn.Conv2d(in_channels, code_dim, 1)
        self.out_channels = self.code_dim
        codebook = torch.randn(self.codebook_size, self.code_dim)
        self.register_buffer("codebook", codebook)
        self.register_buffer("ema_count", torch.ones(self.codebook_size))
        self.register_buffer("ema_sum", codebook.clone())
        self.register_buffer("initialised", torch.tensor(init == "normal"))

    @staticmethod
    def _flatten(e: torch.Tensor) -> torch.Tensor:
        return e.permute(0, 2, 3, 1).reshape(-1, e.shape[1])

    def nearest(self, flat: torch.Tensor) -> torch.Tensor:
        """Index of the nearest code (squared Euclidean distance) for each row of ``flat``."""
        d = flat.pow(2).sum(1, keepdim=True) - 2.0 * flat @ self.codebook.t() + self.codebook.pow(2).sum(1)[None, :]
        return d.argmin(1)

    @torch.no_grad()
    def _init_from_data(self, flat: torch.Tensor) -> None:
        g = torch.Generator().manual_seed(self.seed)
        n = flat.shape[0]
        if n >= self.codebook_size:
            idx = torch.randperm(n, generator=g)[: self.codebook_size]
        else:
            idx = torch.randint(n, (self.codebook_size,), generator=g)
        self.codebook.copy_(flat[idx.to(flat.device)])
        self.ema_sum.copy_(self.codebook)
        self.ema_count.fill_(1.0)
        self.initialised.fill_(True)

    @torch.no_grad()
    def ema_update(self, flat: torch.Tensor, idx: torch.Tensor) -> None:
        """One EMA step of the codebook toward the vectors assigned to each code."""
        onehot = F.one_hot(idx, self.codebook_size).to(flat.dtype)
        count = onehot.sum(0)
        total = onehot.t() @ flat
        self.ema_count.mul_(self.decay).add_(count, alpha=1.0 - self.decay)
        self.ema_sum.mul_(self.decay).add_(total, alpha=1.0 - self.decay)
        n = self.ema_count.sum()
        smoothed = (self.ema_count + self.eps) / (n + self.codebook_size * self.eps) * n
        self.codebook.copy_(self.ema_sum / smoothed[:, None])

    def forward(self, x: torch.Tensor):
        e = self.proj(x)
        flat = self._flatten(e)
        if self.training and not bool(self.initialised):
            self._init_from_data(flat.detach())
        idx = self.nearest(flat.detach())
        q_flat = self.codebook[idx]
        q = q_flat.view(e.shape[0], e.shape[2], e.shape[3], e.shape[1]).permute(0, 3, 1, 2)
        commit = F.mse_loss(e, q.detach())
        z = e + (q - e).detach()
        if self.training:
            self.ema_update(flat.detach(), idx)
        with torch.no_grad():
            p = torch.bincount(idx, minlength=self.codebook_size).to(flat.dtype) / idx.numel()
            perplexity = torch.exp(-(p * torch.log(p + 1e-10)).sum())
        parts = {
            "vq_commit": commit.detach(),
            "vq_perplexity": perplexity,
            "vq_codes_used": (p > 0).sum().to(flat.dtype),
        }
        return z, self.beta * commit, parts
