"""The Dense action decoder of ConvVQDense: FC layers from one frame's embedding to an action.

Thesis sec. 5.3: two fully connected layers of 360 units, then the 5-D action, trained
with the squared error of eq. 5.3 (taken here as the mean over batch and action values,
the same reduction as the commitment loss it is added to).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from reap.core.nn.heads.base import ActionHead


class DenseHead(ActionHead):
    obs_horizon = action_horizon = exec_horizon = 1

    def __init__(self, in_dim: int, action_dim: int = 5, hidden=(360, 360)):
        super().__init__()
        layers: list[nn.Module] = []
        d = int(in_dim)
        for width in hidden:
            layers += [nn.Linear(d, int(width)), nn.ReLU()]
            d = int(width)
        layers.append(nn.Linear(d, int(action_dim)))
        self.net = nn.Sequential(*layers)

    def forward(self, emb: torch.Tensor) -> torch.Tensor:
        """(B, D) embedding -> (B, action_dim) normalised action."""
        return self.net(emb)

    def loss(self, emb, actions):
        mse = F.mse_loss(self.net(emb[:, -1]), actions[:, 0])
        return mse, {"bc_mse": mse.detach()}

    def predict(self, emb, generator=None):
        return self.net(emb[:, -1]).unsqueeze(1)
