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


class SimulatedGantry:
    """Chapter 6's gantry (``reap.ch6.env.GantryPickEnv``) as a ``runner.Robot``, run as its
    evaluation runs a trial (``reap.ch6.servoing.servo_rollout``).

    A command is ``(v_x, v_y, v_z, servo_done)`` in the gripper's frame: the velocity is
    turned into the world frame by the current yaw and held for one control step.  Once
    ``servo_done`` is set, or ``max_servo_seconds`` of servoing have passed, the gantry runs
    its manipulation: the expert demonstration's grasp, twist and lift replayed open loop
    (``reap.ch6.replay``), and the trial succeeds if the mushroom is still held after the
    lift.  A hardware driver does the same with its own grasp program.
    """

    def __init__(self, env, segment, max_servo_seconds: float, **reset_options):
        from reap.ch6.replay import replay
        from reap.ch6.servoing import yaw_rotation

        self.env, self.segment, self._replay, self._rotation = env, segment, replay, yaw_rotation
        self.max_steps = int(round(max_servo_seconds * env.config.control_hz))
        self._obs, info = env.reset(options=reset_options)
        self._yaw = float(info["state"]["yaw"])
        self.steps = 0
        self.done = self.success = self.servo_done = False

    def observe(self) -> dict:
        return self._obs

    def send(self, command) -> None:
        command = np.asarray(command, np.float64).reshape(4)
        if command[3] > 0.5 or self.steps >= self.max_steps:
            self.servo_done = bool(command[3] > 0.5)
            self.success = bool(self._replay(self.env, self.segment, trace=False)["success"])
            self.done = True
            return
        action = np.zeros(5, np.float32)
        action[:3] = self._rotation(self._yaw) @ command[:3]
        self._obs, _, _, _, info = self.env.step(action)
        self._yaw = float(info["state"]["yaw"])
        self.steps += 1

    def stop(self) -> None:
        """Nothing to bring to rest: the trial ends with the manipulation replayed."""
