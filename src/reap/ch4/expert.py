"""The rule-based expert of chapter 4: approach, grasp, twist, pull.

It reads the privileged state (mushroom pose, its own pose and finger force), as the
thesis's expert does, and outputs the same 8-D velocity action the agent learns.
`twist_angle=0` gives the "pull alone" behaviour used to show that the mushroom then
slips out of a force-limited grasp.

The twist ends at a fixed world yaw (`twist_to_yaw`), not a fixed angle past the start.
The agent sees one image and nothing else (the thesis's observation), and the image shows
where the gripper points now (the casing soil is fixed around the mushroom) but not where
it started; with a random start yaw, "stop after 90 degrees" would be a label the image
cannot explain, and an image-only agent would stop its twist at the wrong moment.  The
fixed end yaw is far enough round that every start in the env's range turns at least
`twist_angle`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from reap.ch4 import panda_hand


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


@dataclass
class ScriptedExpert:
    """A phase machine; `act(state)` returns the next action."""

    max_linear_speed: float = 0.12
    gain: float = 3.0  # 1/s, proportional gain of the approach
    grasp_force: float = 1.0  # N
    twist_angle: float = math.pi / 2  # rad, the least twist; enough to exceed yield at the softest E, nu
    # World yaw the twist ends at: past the start range's clockwise end by `twist_angle`
    # (EnvConfig.start_yaw_range is 0.6 rad).  None: end `twist_angle` past the start.
    twist_to_yaw: float | None = -(math.pi / 2 + 0.6)
    twist_speed: float = 1.2  # rad/s
    pull_speed: float = 0.08  # m/s
    close_steps: int = 6  # control steps to let the squeeze build up
    align_tol: float = 0.003  # m
    hover: float = 0.025  # m of fingertip clearance above the cap while aligning

    def __post_init__(self) -> None:
        self.phase = "align"
        self._counter = 0
        self._twist_start: float | None = None

    def reset(self) -> None:
        self.__post_init__()

    def _grasp_hand_height(self, state: dict) -> float:
        """Hand height that puts the finger pads around the cap's middle."""
        params = state["params"]
        stem_base_z = 0.0
        return stem_base_z + params.cap_centre_height + panda_hand.GRASP_POINT_Z - 0.004

    def act(self, state: dict) -> np.ndarray:
        action = np.zeros(8, np.float32)
        pos, yaw = state["ee_pos"], state["ee_yaw"]
        target_xy = state["mushroom_pos"][:2]
        grasp_z = self._grasp_hand_height(state)
        hover_z = grasp_z + state["params"].cap_height / 2 + self.hover
        v_max = self.max_linear_speed

        def move_to(target: np.ndarray) -> np.ndarray:
            return np.clip(self.gain * (target - pos), -v_max, v_max)

        if self.phase == "align":
            target = np.array([*target_xy, max(hover_z, min(pos[2], hover_z + 0.03))])
            action[:3] = move_to(target)
            if np.linalg.norm(target_xy - pos[:2]) < self.align_tol and abs(pos[2] - target[2]) < 0.01:
                self.phase = "descend"
        elif self.phase == "descend":
            action[:3] = move_to(np.array([*target_xy, grasp_z]))
            if abs(pos[2] - grasp_z) < 0.002:
                self.phase = "close"
        elif self.phase == "close":
            action[:3] = move_to(np.array([*target_xy, grasp_z]))
            action[6], action[7] = 1.0, self.grasp_force
            self._counter += 1
            if self._counter >= self.close_steps and state["finger_force"] > 0.5 * self.grasp_force:
                self.phase = "twist" if self.twist_angle > 0 else "pull"
                self._twist_start = yaw
                end = yaw - self.twist_angle  # clockwise seen from above
                if self.twist_to_yaw is not None and _wrap(self.twist_to_yaw - end) <= 0:
                    end = self.twist_to_yaw
                self._twist_end = end
        elif self.phase == "twist":
            action[6], action[7] = 1.0, self.grasp_force
            remaining = _wrap(yaw - self._twist_end)
            action[5] = -min(self.twist_speed, 4.0 * remaining + 0.2)  # twist clockwise seen from above
            if remaining <= 0.02:
                self.phase = "pull"
        if self.phase == "pull":
            action[6], action[7] = 1.0, self.grasp_force
            action[2] = self.pull_speed
        return action
