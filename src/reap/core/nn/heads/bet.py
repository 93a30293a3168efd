"""Behaviour Transformer head (Shafiullah et al. 2022), small, over a short embedding history.

BeT splits each action into a discrete bin and a continuous residual:
    a = c_k + o_k,  c_k = nearest k-means centre of the training actions.
A minGPT-style causal transformer reads the last ``window`` frame embeddings and, at
every position, outputs logits over the K bins and one offset per bin.  Training loss
(as the reference implementation, MinGPT.get_latent_and_loss):
    focal loss (gamma) over bins  +  offset_loss_scale * MSE(offset of the *true* bin).
At inference the bin of the last position is the most likely one (``sample: false``, the
default), or is sampled from softmax(logits / temperature) with an explicit
torch.Generator (``sample: true``, as the reference implementation does); its centre
plus predicted offset is the action.  The most likely bin is the default because the
task has one right action per state (no multi-modal choice for sampling to keep), and a
bin distribution learnt from tens of demonstrations spreads enough mass over wrong bins
that sampling picks one every few steps.

Bins are fitted by ``fit_bins`` (seeded sklearn KMeans) on the normalised training
actions before training; they are buffers, so a checkpoint carries them.  The number of
bins is a spec parameter, chosen by the tune stage.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from reap.core.nn.heads.base import ActionHead


# --------------------------------------------------------------------------- k-means bins
def fit_kmeans_centres(
    actions: np.ndarray, n_bins: int, seed: int, max_samples: int = 100_000, n_init: int = 3
) -> np.ndarray:
    """(n_bins, A) k-means centres of ``actions`` (N, A); seeded, sub-sampled for speed."""
    from sklearn.cluster import KMeans

    x = np.asarray(actions, dtype=np.float64).reshape(-1, np.shape(actions)[-1])
    if x.shape[0] < n_bins:
        raise ValueError(f"{x.shape[0]} actions cannot make {n_bins} k-means bins")
    if x.shape[0] > max_samples:
        rows = np.random.default_rng(seed).choice(x.shape[0], max_samples, replace=False)
        x = x[np.sort(rows)]
    km = KMeans(n_clusters=int(n_bins), n_init=int(n_init), random_state=int(seed)).fit(x)
    return km.cluster_centers_.astype(np.float32)


# --------------------------------------------------------------------------- minGPT
class CausalSelfAttention(nn.Module):
    def __init__(self, n_embd: int, n_head: int, attn_pdrop: float, resid_pdrop: float):
        super().__init__()
        if n_embd % n_head:
            raise ValueError(f"n_embd {n_embd} not divisible by n_head {n_head}")
        self.n_head = n_head
        self.qkv = nn.Linear(n_embd, 3 * n_embd)
        self.proj = nn.Linear(n_embd, n_embd)
        self.attn_pdrop = attn_pdrop
        self.resid_drop = nn.Dropout(resid_pdrop)

    def forward(self, x):
        b, t, c = x.shape
        q, k, v = self.qkv(x).view(b, t, 3, self.n_head, c // self.n_head).permute(2, 0, 3, 1, 4)
        y = F.scaled_dot_product_attention(q, k, v, is_causal=True, dropout_p=self.attn_pdrop if self.training else 0.0)
        return self.resid_drop(self.proj(y.transpose(1, 2).reshape(b, t, c)))


class Block(nn.Module):
    def __init__(self, n_embd, n_head, attn_pdrop, resid_pdrop):
        super().__init__()
        self.ln1 = nn.LayerNorm(n_embd)
        self.attn = CausalSelfAttention(n_embd, n_head, attn_pdrop, resid_pdrop)
        self.ln2 = nn.LayerNorm(n_embd)
        self.mlp = nn.Sequential(
            nn.Linear(n_embd, 4 * n_embd), nn.GELU(), nn.Linear(4 * n_embd, n_embd), nn.Dropout(resid_pdrop)
        )

    def forward(self, x):
        x = x + self.attn(self.ln1(x))
        return x + self.mlp(self.ln2(x))


class MinGPT(nn.Module):
    """Continuous-input GPT: Linear(in) + learned positions -> causal blocks -> Linear(out)."""

    def __init__(
        self,
        in_dim: int,
        out_dim: int,
        block_size: int,
        n_layer: int = 4,
        n_head: int = 4,
        n_embd: int = 128,
        dropout: float = 0.1,
    ):
        super().__init__()
        self.block_size = int(block_size)
        self.inp = nn.Linear(in_dim, n_embd)
        self.pos = nn.Parameter(torch.zeros(1, self.block_size, n_embd))
        self.drop = nn.Dropout(dropout)
        self.blocks = nn.Sequential(*[Block(n_embd, n_head, dropout, dropout) for _ in range(n_layer)])
        self.ln_f = nn.LayerNorm(n_embd)
        self.out = nn.Linear(n_embd, out_dim)
        self.apply(self._init)

    @staticmethod
    def _init(m):  # minGPT's initialisation
        if isinstance(m, nn.Linear):
            nn.init.normal_(m.weight, 0.0, 0.02)
            nn.init.zeros_(m.bias)
        elif isinstance(m, nn.LayerNorm):
            nn.init.ones_(m.weight)
            nn.init.zeros_(m.bias)

    def forward(self, x):
        t = x.shape[1]
        if t > self.block_size:
            raise ValueError(f"sequence of {t} longer than the context of {self.block_size}")
        h = self.drop(self.inp(x) + self.pos[:, :t])
        return self.out(self.ln_f(self.blocks(h)))


def focal_loss(logits: torch.Tensor, target: torch.Tensor, gamma: float) -> torch.Tensor:
    """Mean of -(1 - p_t)^gamma log p_t (Lin et al. 2017); gamma = 0 is cross-entropy."""
    logp = F.log_softmax(logits, dim=-1).gather(-1, target[..., None]).squeeze(-1)
    return (-(1.0 - logp.exp()).pow(gamma) * logp).mean()


# --------------------------------------------------------------------------- head
class BeTHead(ActionHead):
    exec_horizon = 1
    fixed_history = False  # causal: a shorter history at the episode start is fine

    def __init__(
        self,
        in_dim: int,
        action_dim: int = 5,
        n_bins: int = 32,
        window: int = 3,
        n_layer: int = 4,
        n_head: int = 4,
        n_embd: int = 128,
        dropout: float = 0.1,
        focal_gamma: float = 2.0,
        offset_loss_scale: float = 1.0,
        temperature: float = 1.0,
        sample: bool = False,
        seed: int = 0,
        kmeans_max_samples: int = 100_000,
    ):
        super().__init__()
        self.obs_horizon = self.action_horizon = int(window)
        self.n_bins, self.action_dim = int(n_bins), int(action_dim)
        self.focal_gamma, self.offset_loss_scale = float(focal_gamma), float(offset_loss_scale)
        self.temperature, self.sample = float(temperature), bool(sample)
        self.seed, self.kmeans_max_samples = int(seed), int(kmeans_max_samples)
        self.gpt = MinGPT(
            in_dim, self.n_bins * (1 + self.action_dim), self.obs_horizon, n_layer, n_head, n_embd, dropout
        )
        self.register_buffer("bin_centres", torch.zeros(self.n_bins, self.action_dim))
        self.register_buffer("bins_fitted", torch.tensor(False))

    # ---- bins
    def fit_bins(self, actions) -> None:
        """Fit the k-means centres on normalised training actions (N, A) or (..., A)."""
        c = fit_kmeans_centres(np.asarray(actions), self.n_bins, self.seed, self.kmeans_max_samples)
        self.bin_centres.copy_(torch.from_numpy(c))
        self.bins_fitted.fill_(True)

    def fit_actions(self, actions) -> None:
        self.fit_bins(actions)

    def _check_bins(self):
        if not bool(self.bins_fitted):
            raise RuntimeError("BeT action bins are not fitted: call fit_bins(training actions)")

    def encode_actions(self, actions: torch.Tensor):
        """(bin index (...), offset (..., A)) with actions == centre[bin] + offset."""
        self._check_bins()
        flat = actions.reshape(-1, self.action_dim)
        idx = torch.cdist(flat, self.bin_centres).argmin(1)
        offset = flat - self.bin_centres[idx]
        return idx.view(actions.shape[:-1]), offset.view(actions.shape)

    def decode_actions(self, idx: torch.Tensor, offset: torch.Tensor) -> torch.Tensor:
        return self.bin_centres[idx] + offset

    # ---- model
    def _logits_offsets(self, emb):
        out = self.gpt(emb)
        logits = out[..., : self.n_bins]
        offsets = out[..., self.n_bins :].reshape(*out.shape[:-1], self.n_bins, self.action_dim)
        return logits, offsets

    def loss(self, emb, actions):
        idx, offset = self.encode_actions(actions)
        logits, offsets = self._logits_offsets(emb)
        cls = focal_loss(logits, idx, self.focal_gamma)
        pick = idx[..., None, None].expand(*idx.shape, 1, self.action_dim)
        chosen = offsets.gather(-2, pick).squeeze(-2)
        off = F.mse_loss(chosen, offset)
        total = cls + self.offset_loss_scale * off
        return total, {"bet_class": cls.detach(), "bet_offset": off.detach()}

    def predict(self, emb, generator=None):
        self._check_bins()
        logits, offsets = self._logits_offsets(emb[:, -self.obs_horizon :])
        logits, offsets = logits[:, -1], offsets[:, -1]  # (B, K), (B, K, A)
        if self.sample:
            probs = F.softmax(logits / self.temperature, dim=-1)
            # sampled on the CPU, where the generator lives, whatever device the model is on
            idx = torch.multinomial(probs.cpu(), 1, generator=generator).squeeze(1).to(logits.device)
        else:
            idx = logits.argmax(-1)
        a = self.bin_centres[idx] + offsets[torch.arange(idx.shape[0], device=idx.device), idx]
        return a.unsqueeze(1)
