"""The behavioural-cloning head: a plain MLP from the embedding u = g_mu(o) to an action."""

from __future__ import annotations

from torch import nn


class MLPHead(nn.Module):
    """Linear-ReLU stack ending in a linear layer (actions are regressed, eq. 4.3)."""

    def __init__(self, in_dim: int, hidden=(256, 256), out_dim: int = 8):
        super().__init__()
        layers: list[nn.Module] = []
        d = in_dim
        for width in hidden:
            layers += [nn.Linear(d, int(width)), nn.ReLU()]
            d = int(width)
        layers.append(nn.Linear(d, out_dim))
        self.net = nn.Sequential(*layers)

    def forward(self, u):
        return self.net(u)
