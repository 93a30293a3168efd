"""The shared EMA vector quantiser (reap.core.nn.vq), made affordable at chapter 6's sizes.

Table 6.1 quantises a 14x21 grid against 1,024 codes, 5 frames per sample: a batch of 64
windows is 94,080 vectors, and the parent class's dense formulation (a full distance
matrix with the |e|^2 term, and a one-hot matrix for the EMA sums) then moves ~400 MB
per step and dominates training.  This subclass computes exactly the same quantities
(same argmin, same EMA counts and sums) with a fused, chunked distance computation
(|e|^2 is dropped: it does not change the argmin) and scatter-adds for the EMA
statistics.  Everything else (straight-through estimator, commitment loss, data
initialisation, Laplace smoothing, buffers) is the parent's.

Dead-code restart (`restart_below` > 0): with 1,024 codes on 294 positions per frame the
encoder moves away from the codes it was initialised with faster than the EMA follows,
and the assignments collapse onto a handful of codes (perplexity ~1, measured), which
leaves the decoder a constant input.  After each EMA step, codes whose EMA count has
fallen below `restart_below` times the mean count are moved onto randomly chosen vectors of the current
batch (a seeded generator, so training stays deterministic), the standard remedy
(Dhariwal et al. 2020, Jukebox; Zeghidour et al. 2021, SoundStream).  0 switches it off.
"""

from __future__ import annotations

import torch

from reap.core.nn.vq import VectorQuantizerEMA

CHUNK = 8192  # rows per distance block: 8192 x 1024 floats = 32 MB


class ChunkedVectorQuantizerEMA(VectorQuantizerEMA):
    def __init__(self, *args, restart_below: float = 0.0, **kwargs):
        super().__init__(*args, **kwargs)
        self.restart_below = float(restart_below)
        self._restart_gen = torch.Generator().manual_seed(self.seed + 0x5EED)

    def nearest(self, flat: torch.Tensor) -> torch.Tensor:
        sq = self.codebook.pow(2).sum(1)
        out = torch.empty(flat.shape[0], dtype=torch.long, device=flat.device)
        for i in range(0, flat.shape[0], CHUNK):
            block = flat[i : i + CHUNK]
            out[i : i + CHUNK] = torch.addmm(sq, block, self.codebook.t(), alpha=-2.0).argmin(1)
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
        if self.restart_below > 0:
            mean = self.ema_count.sum() / self.codebook_size
            dead = torch.nonzero(self.ema_count < self.restart_below * mean).flatten()
            if len(dead):
                pick = torch.randint(flat.shape[0], (len(dead),), generator=self._restart_gen).to(flat.device)
                self.codebook[dead] = flat[pick]
                self.ema_sum[dead] = flat[pick]
                self.ema_count[dead] = 1.0
