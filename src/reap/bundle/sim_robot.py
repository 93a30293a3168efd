"""The simulated xArm6 as a ``runner.Robot``: what a bundle is driven through before it leaves."""

from __future__ import annotations

import numpy as np

from reap.ch5.rollout import EVAL_CONTROL_HZ
from reap.sims.xarm.pick import XArmPickEnv


class SimulatedXArm:
    """Chapter 5's scene reset on one evaluation trial (mock-up and generator), as the eager
    evaluation resets it (``reap.core.rollout.run_episode``), so outcomes pair trial by trial."""

    def __init__(self, env: XArmPickEnv, mockup_id: int, rng: np.random.Generator, control_hz: float = EVAL_CONTROL_HZ):
        self.env = env
        options = {"mockup_id": int(mockup_id), "control_hz": float(control_hz), "rng": rng}
        self._obs, _ = env.reset(options=options)
        self.done = self.success = False

    def observe(self) -> dict:
        return self._obs

    def send(self, command) -> None:
        self._obs, _, terminated, truncated, info = self.env.step(np.asarray(command, np.float32))
        self.success, self.done = bool(info["success"]), bool(terminated or truncated)

    def stop(self) -> None:
        """Nothing to bring to rest: the episode's end freezes the simulation."""
