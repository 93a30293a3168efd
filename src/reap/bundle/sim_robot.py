"""The simulated robots as a ``runner.Robot``: what a bundle is driven through before it leaves."""

from __future__ import annotations

import numpy as np


class SimulatedRobot:
    """A chapter's Gymnasium scene reset on one evaluation trial with the options its eager
    evaluation passes (``reap.core.rollout.run_episode``: the trial's generator under
    ``rng``, chapter 5's mock-up and control rate), so outcomes pair trial by trial."""

    def __init__(self, env, **reset_options):
        self.env = env
        self._obs, _ = env.reset(options=reset_options)
        self.done = self.success = False

    def observe(self) -> dict:
        return self._obs

    def send(self, command) -> None:
        self._obs, _, terminated, truncated, info = self.env.step(np.asarray(command, np.float32))
        self.success, self.done = bool(info["success"]), bool(terminated or truncated)

    def stop(self) -> None:
        """Nothing to bring to rest: the episode's end freezes the simulation."""
