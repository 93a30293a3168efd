"""Random trajectories from an Ornstein-Uhlenbeck process (thesis §4.1, ref. [93]).

Cheap to collect, no expert needed: they show the representation module the variety of
views it will meet.  The velocity part is a mean-reverting OU process; the close
trigger and the desired force are OU processes squashed into their ranges, so the
gripper opens and closes at random too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class OrnsteinUhlenbeckPolicy:
    """dx = theta (mu - x) dt + sigma sqrt(dt) dW, per action dimension."""

    rng: np.random.Generator
    max_linear_speed: float = 0.12
    max_angular_speed: float = 1.5
    force_limit: float = 1.0
    theta: float = 1.0  # 1/s: mean reversion
    sigma: float = 1.2  # in units of the action range per sqrt(s)
    dt: float = 0.05
    downward_bias: float = 0.15  # mean vertical speed, fraction of max: keeps the mushroom in view

    def __post_init__(self) -> None:
        self.state = np.zeros(8)

    def reset(self) -> None:
        self.state = self.rng.normal(0.0, 0.3, size=8)

    def act(self, _state: dict | None = None) -> np.ndarray:
        mu = np.zeros(8)
        mu[2] = -self.downward_bias
        noise = self.rng.normal(size=8)
        self.state = self.state + self.theta * (mu - self.state) * self.dt + self.sigma * np.sqrt(self.dt) * noise
        unit = np.tanh(self.state)
        action = np.empty(8, np.float32)
        action[:3] = unit[:3] * self.max_linear_speed
        action[3:6] = unit[3:6] * self.max_angular_speed * np.array([0.2, 0.2, 1.0])  # mostly yaw, little tilt
        action[6] = 0.5 * (unit[6] + 1.0)
        action[7] = 0.5 * (unit[7] + 1.0) * self.force_limit
        return action
