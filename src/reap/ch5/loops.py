"""Chapter-5 batches, augmentation and validation: what chapter 5 hands the core loop.

Every variant trains on ``policy.loss(batch)`` (head loss plus the bottleneck's own term:
commitment for VQ, KL for VE), end to end through the encoder unless it is frozen; the
epochs themselves are ``reap.core.train``'s (reap.ch5.train says which recipe).

Validation reports two numbers, because they answer different questions:

* ``val_loss`` -- the training loss on held-out demonstrations.  It is the natural early
  warning, but its scale depends on the head and even on head settings (BeT's focal loss
  over 16 bins is not comparable with one over 48), so it can only compare runs that
  differ in nothing the loss depends on.
* ``val_action_mse`` -- the squared error, in normalised units, of the actions the policy
  would execute from the current frame (Dense: its regression; BeT: the most likely bin
  plus its offset; DP: a full reverse-diffusion sample with a fixed generator).  It means
  the same thing for every variant and setting, so it is what tuning BeT's bins compares.

Validation runs in eval mode (VQ codebook frozen, VE mean, no dropout) with torch's RNG
forked and reseeded, so its noise (DP timesteps, sampling) is the same every epoch and
the training stream is not disturbed by how often validation runs.
"""

from __future__ import annotations

import numpy as np
import torch

from reap.core.nn.heads import executed_action_error, most_likely_bins
from reap.core.seeding import derived_seed, forked_rng

_VAL_LOSS_TAG, _VAL_ACT_TAG = 0x7A11, 0x7A12


class WindowBatches:
    """Assembles batches {obs | features, proprio, actions} from window index arrays.

    ``source`` is either the uint8 frames (N, 3, H, W), scaled to [0, 1] per batch, or
    cached float features of a frozen encoder (N, C, h, w).  ``proprio`` (N, P) holds
    the raw proprioceptive features of every step (P may be 0).
    """

    def __init__(
        self,
        source: torch.Tensor,
        actions: torch.Tensor,
        obs_idx: np.ndarray,
        act_idx: np.ndarray,
        device: torch.device,
        features: bool = False,
        proprio: torch.Tensor | None = None,
    ):
        self.source, self.actions = source, actions
        self.proprio = proprio if proprio is not None else torch.zeros(len(source), 0)
        self.obs_idx = torch.as_tensor(obs_idx, dtype=torch.long)
        self.act_idx = torch.as_tensor(act_idx, dtype=torch.long)
        self.device, self.features = device, features

    def __len__(self) -> int:
        return int(self.obs_idx.shape[0])

    def batch(self, rows: torch.Tensor) -> dict:
        obs = self.source[self.obs_idx[rows]]
        if obs.dtype == torch.uint8:
            obs = obs.float().div_(255.0)
        key = "features" if self.features else "obs"
        return {
            key: obs.to(self.device),
            "proprio": self.proprio[self.obs_idx[rows]].to(self.device),
            "actions": self.actions[self.act_idx[rows]].to(self.device),
        }


def augment_images(
    obs: torch.Tensor, generator: torch.Generator, shift: int = 0, brightness: float = 0.0, contrast: float = 0.0
) -> torch.Tensor:
    """Random shift, brightness and contrast of (B, T, 3, H, W) images in [0, 1], per window.

    Every frame of one window gets the same draw, so the motion between a Diffusion
    Policy's two frames is kept.  Shift: pad ``shift`` pixels by repeating the edge, crop
    back at a random offset (DrQ, and the random crops of robomimic and diffusion_policy).
    Brightness scales the image by U(1 - b, 1 + b); contrast scales its deviation from the
    window's mean by U(1 - c, 1 + c).  The draws come from ``generator`` alone.
    """
    b, t, c, h, w = obs.shape
    x = obs
    if shift > 0:
        padded = torch.nn.functional.pad(obs.reshape(b, t * c, h, w), (shift,) * 4, mode="replicate")
        offsets = torch.randint(0, 2 * shift + 1, (b, 2), generator=generator).tolist()
        x = torch.stack([padded[i, :, dy : dy + h, dx : dx + w] for i, (dy, dx) in enumerate(offsets)])
        x = x.view(b, t, c, h, w)
    if brightness > 0:
        factor = 1.0 + (torch.rand(b, generator=generator) * 2 - 1) * brightness
        x = x * factor.to(x.device).view(b, 1, 1, 1, 1)
    if contrast > 0:
        factor = 1.0 + (torch.rand(b, generator=generator) * 2 - 1) * contrast
        mean = x.mean(dim=(1, 2, 3, 4), keepdim=True)
        x = (x - mean) * factor.to(x.device).view(b, 1, 1, 1, 1) + mean
    return x.clamp(0.0, 1.0) if (brightness > 0 or contrast > 0) else x


def _accumulate(totals: dict, parts: dict, weight: int) -> None:
    for k, v in parts.items():
        totals[k] = totals.get(k, 0.0) + weight * float(v)


@torch.no_grad()
def validation_loss(policy, batches: WindowBatches, seed: int, batch_size: int = 256) -> dict:
    """Sample-weighted mean loss parts on held-out windows (eval mode, fixed noise)."""
    was = policy.training
    policy.eval()
    totals: dict = {}
    n = 0
    try:
        with forked_rng(derived_seed(seed, _VAL_LOSS_TAG)):  # the CPU's and CUDA's generators restored after
            for i in range(0, len(batches), batch_size):
                rows = torch.arange(i, min(i + batch_size, len(batches)))
                _, parts = policy.loss(batches.batch(rows))
                _accumulate(totals, parts, len(rows))
                n += len(rows)
    finally:
        policy.train(was)
    return {k: v / max(n, 1) for k, v in totals.items()}


def _embed_windows(policy, batch: dict) -> torch.Tensor:
    """(B, T, D + P) head inputs of a batch: image embeddings and proprioception."""
    features = "features" in batch
    return policy.encode_windows(batch["features"] if features else batch["obs"], features, batch.get("proprio"))[0]


@torch.no_grad()
def validation_action_mse(policy, batches: WindowBatches, rows: np.ndarray, seed: int, batch_size: int = 256) -> float:
    """Mean squared error of the executed actions from each window's current frame."""
    if len(rows) == 0:
        return float("nan")
    was = policy.training
    policy.eval()
    g = torch.Generator().manual_seed(derived_seed(seed, _VAL_ACT_TAG))
    total, n = 0.0, 0
    try:
        rows = torch.as_tensor(rows, dtype=torch.long)
        with most_likely_bins(policy.head) as head:  # BeT: the most likely bin, not a draw
            for i in range(0, len(rows), batch_size):
                batch = batches.batch(rows[i : i + batch_size])
                total += float(executed_action_error(head, _embed_windows(policy, batch), batch["actions"], g).sum())
                n += int(batch["actions"].shape[0])
    finally:
        policy.train(was)
    return total / max(n, 1)
