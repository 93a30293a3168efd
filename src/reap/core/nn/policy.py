"""What chapters 7a's and 7b's policies share: a head over a window of frames, with actions
and proprioception standardised by the training data's statistics (kept as buffers, so a
checkpoint carries them).  A subclass builds its encoders and ``head`` and defines
``embed_batch(batch)``, the (B, T, D) head input of a training batch."""

from __future__ import annotations

import numpy as np
import torch
from torch import nn


class StandardisedPolicy(nn.Module):
    def register_statistics(self, action_dim: int, proprio_dim: int) -> None:
        for name, size in (("action", action_dim), ("proprio", proprio_dim)):
            self.register_buffer(f"{name}_mean", torch.zeros(size))
            self.register_buffer(f"{name}_std", torch.ones(size))

    @property
    def obs_horizon(self) -> int:
        return int(self.head.obs_horizon)

    @property
    def action_horizon(self) -> int:
        return int(self.head.action_horizon)

    @property
    def exec_horizon(self) -> int:
        return int(self.head.exec_horizon)

    def fit_statistics(self, actions: np.ndarray, proprio: np.ndarray) -> None:
        """Standardisation of actions and proprioception from the training data; then the head's fit
        to the normalised actions (BeT's bins, Diffusion Policy's clip range)."""
        for name, values in (("action", actions), ("proprio", proprio)):
            values = torch.as_tensor(np.asarray(values), dtype=torch.float32)
            getattr(self, f"{name}_mean").copy_(values.mean(0))
            getattr(self, f"{name}_std").copy_(values.std(0).clamp_min(1e-3))
        self.head.fit_actions(self.normalise_actions(torch.as_tensor(np.asarray(actions), dtype=torch.float32)))

    def normalise_actions(self, actions: torch.Tensor) -> torch.Tensor:
        return (actions - self.action_mean) / self.action_std

    def normalise_proprio(self, proprio: torch.Tensor) -> torch.Tensor:
        return (proprio - self.proprio_mean) / self.proprio_std

    def embed_batch(self, batch: dict) -> torch.Tensor:
        raise NotImplementedError

    def loss(self, batch: dict):
        """The head's loss on a batch whose ``actions`` are raw, (B, action_horizon, A)."""
        return self.head.loss(self.embed_batch(batch), self.normalise_actions(batch["actions"]))
