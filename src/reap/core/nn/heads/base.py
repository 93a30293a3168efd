"""What every action decoder provides, so the policy can treat them alike.

A head sees embeddings, never images: ``emb`` is (B, T_obs, D), the flattened bottleneck
output of the last T_obs frames, oldest first.  Actions are in normalised units.

Time alignment (the data loader cuts windows to match): ``actions[:, j]`` is the action
taken at the time of observation frame j for j < T_obs, and continues into the future for
j >= T_obs.  So a Dense head (T_obs = T_act = 1) regresses the action of its frame, BeT
(T_obs = T_act = window) predicts one action per frame causally, and Diffusion Policy
(T_obs = 2, T_act = 16) denoises a 16-step chunk starting at the older frame and executes
the 8 actions from the current frame on, as in Chi et al. 2023.
"""

from __future__ import annotations

import torch
from torch import nn


class ActionHead(nn.Module):
    """Interface: horizons plus ``loss`` (training) and ``predict`` (inference)."""

    #: frames of embeddings the head reads
    obs_horizon: int = 1
    #: actions per training window
    action_horizon: int = 1
    #: actions returned per inference call
    exec_horizon: int = 1
    #: True if predict needs exactly obs_horizon frames (a short history is padded)
    fixed_history: bool = True

    def loss(self, emb: torch.Tensor, actions: torch.Tensor):
        """(scalar loss, {name: detached scalar}) for a batch of windows."""
        raise NotImplementedError

    def predict(self, emb: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        """(B, exec_horizon, action_dim) normalised actions; emb may hold <= obs_horizon frames."""
        raise NotImplementedError

    def fit_actions(self, actions) -> None:
        """Fit what the head takes from the normalised training actions (N, A) before training:
        BeT its k-means bins, Diffusion Policy its clip range; nothing by default."""
