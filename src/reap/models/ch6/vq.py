"""Chapter 5's EMA vector quantiser, made affordable at chapter 6's sizes.

Table 6.1 quantises a 14x21 grid against 1,024 codes, 5 frames per sample: a batch of 64
windows is 94,080 vectors, and the parent class's dense formulation (a full distance
matrix with the |e|^2 term, and a one-hot matrix for the EMA sums) then moves ~400 MB
per step and dominates training.  This subclass computes exactly the same quantities
(same argmin, same EMA counts and sums) with a fused, chunked distance computation
(|e|^2 is dropped: it does not change the argmin) and scatter-adds for the EMA
statistics.  Everything else (straight-through estimator, commitment loss, data
initialisation, Laplace smoothing, buffers) is the parent's.
"""

from __future__ import annotations

import torch

from reap.models.ch5.bottlenecks import VectorQuantizerEMA

CHUNK = 8192  # rows per distance block: 8192 x 1024 floats = 32 MB


class ChunkedVectorQuantizerEMA(VectorQuantizerEMA):
    def nearest(self, flat: torch.Tensor) -> torch.Tensor:
        sq = self.codebook.pow(2).sum(1)
        out = torch.empty(flat.shape[0], dtype=torch.long, device=flat.device)
        for i in range(0, flat.shape[0], CHUNK):
            block = flat[i:i + CHUNK]
            out[i:i + CHUNK] = torch.addmm(sq, block, self.codebook.t(), alpha=-2.0).argmin(1)
        return out

    @torch.no_grad()
    def ema_update(self, flat: torch.Tensor, idx: torch.Tensor) -> None:
        count = torch.bincount(idx, minlength=self.codebook_size).to(flat.dtype)
        total = torch.zeros_like(self.ema_sum).index_add_(0, idx, flat)
        self.ema_count.mul_(self.decay).add_(count, alpha=1.0 - self.decay)
        self.ema_sum.mul_(self.decay).add_(total, alpha=1.0 - self.decay)
        n = self.ema_count.sum()
        smoothed = (self.ema_count + self.eps) / (n + self.codebook_size * self.eps) * n
        self.codebook.copy_(self.ema_sum / smoothed[:, None])
