"""The rule-based demonstrator of the xArm scene: approach, descend, close, twist, lift.

Chapter 5 records its demonstrations with it, and chapter 7b too (there the cap it reads is
the target's, among several mock-ups).

Like the thesis's expert (§5.3) it reads the mock-up's pose directly (privileged state:
cap centre and the direction of the stem's tilt) and outputs the 5-D task-space action
the policies learn, with v_x, v_y in the gripper frame as the env takes them.  It
centres over the cap, descends to the cap's centre, closes, twists by `twist_angle` to
break the putty bond, and lifts.  `twist_angle=0` gives the "lift alone" behaviour of
Fig 5.4, used to show that the mock-up then slips.

Arrival.  The approach and the descent are proportional, but never slower than
`min_speed`.  A purely proportional descent creeps up on the grasp height for its last
second: those frames, gripper open and all but still, are what the camera and z see
when the expert closes, yet are labelled "keep going".  A policy then hovers at the cap
with a close trigger under the threshold.  With a floor on the speed, the expert is
moving until the step at which it closes, so the label follows from what it sees.

Yaw alignment.  `align_yaw=True` first turns the gripper so that the pads close across
the stem's tilt.  It is off by default: the grasp succeeds at any yaw (the demonstrations
and the evaluation trials show it), and the turn's target is set by the tilt's
direction, a 1-3 pixel cue in the eye-in-hand image, so a policy would have to learn
an action its camera can barely explain.  Without it, yaw changes only in the twist,
when the gripper does not move sideways.


Phase changes depend on time in seconds, never on step counts, so the expert behaves
the same at any control rate (demonstrations are recorded at 30-39 Hz).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from reap.sims.xarm.pick import world_to_gripper, wrap_angle


@dataclass
class PickExpert:
    """A phase machine; `act(state)` returns the next action (v_x, v_y, v_z, omega_yaw, close)."""

    max_speed: float = 0.037  # m/s; with these speeds a demonstration lasts 17-20 s (§5.3)
    lift_speed: float = 0.032  # m/s
    gain: float = 2.0  # 1/s, proportional gain of the approach and descent
    # m/s, the slowest approach and descent: the expert arrives, it does not creep up
    # (see "Arrival" above)
    min_speed: float = 0.012
    yaw_gain: float = 2.0  # 1/s
    max_yaw_rate: float = 0.6  # rad/s
    twist_angle: float = math.radians(45.0)  # 1.5x the bond's break angle
    twist_rate: float = 0.5  # rad/s
    close_seconds: float = 0.8  # time to let the squeeze build up
    xy_tol: float = 0.002  # m
    yaw_tol: float = 0.03  # rad
    z_tol: float = 0.002  # m
    grasp_drop: float = 0.0  # m below the cap centre at which the pads close
    align_yaw: bool = False  # turn the pads across the stem's tilt before descending

    def __post_init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.phase = "align"
        self._phase_start = 0.0
        self._twist_start: float | None = None
        self._grasp_yaw: float | None = None

    def _enter(self, phase: str, state: dict) -> None:
        self.phase = phase
        self._phase_start = state["time"]

    def _grasp_yaw_for(self, state: dict) -> float:
        """Gripper yaw with the x-axis along the tilt (pads close across it), the nearest one.

        Without `align_yaw`, the yaw the gripper already has."""
        if not self.align_yaw:
            return float(state["target_yaw"])
        tilt = state["tilt_yaw"]
        return state["ee_yaw"] + wrap_angle(2 * (tilt - state["ee_yaw"])) / 2

    def act(self, state: dict) -> np.ndarray:
        """The next action, v_x and v_y in the gripper frame (the commanded yaw the env turns them by)."""
        action = self._act_world(state)
        action[:3] = world_to_gripper(action[:3], float(state["target_yaw"]))
        return action

    def _act_world(self, state: dict) -> np.ndarray:
        action = np.zeros(5, np.float32)
        pos, yaw, now = state["ee_pos"], state["ee_yaw"], state["time"]
        cap = state["cap_centre"]
        grasp_z = cap[2] - self.grasp_drop

        def move_to(target: np.ndarray) -> np.ndarray:
            velocity = self.gain * (target - pos)
            speed = float(np.linalg.norm(velocity))
            if speed < 1e-12:
                return velocity
            wanted = float(np.clip(speed, self.min_speed, self.max_speed))
            # never step past the target in one recorded step (at 30 Hz, 0.4 mm at the floor)
            wanted = min(wanted, float(np.linalg.norm(target - pos)) * 30.0)
            return velocity * (wanted / speed)

        def turn_to(target_yaw: float) -> float:
            return float(np.clip(self.yaw_gain * wrap_angle(target_yaw - yaw), -self.max_yaw_rate, self.max_yaw_rate))

        if self.phase == "align":
            if self._grasp_yaw is None:
                self._grasp_yaw = self._grasp_yaw_for(state)
            action[:3] = move_to(np.array([cap[0], cap[1], pos[2]]))
            action[3] = turn_to(self._grasp_yaw)
            above = np.linalg.norm(cap[:2] - pos[:2]) < self.xy_tol
            if above and abs(wrap_angle(self._grasp_yaw - yaw)) < self.yaw_tol:
                self._enter("descend", state)
        elif self.phase == "descend":
            action[:3] = move_to(np.array([cap[0], cap[1], grasp_z]))
            action[3] = turn_to(self._grasp_yaw)
            if abs(pos[2] - grasp_z) < self.z_tol:
                self._enter("close", state)
        elif self.phase == "close":
            action[4] = 1.0
            if now - self._phase_start >= self.close_seconds:
                self._twist_start = yaw
                self._enter("twist" if self.twist_angle > 0 else "lift", state)
        elif self.phase == "twist":
            action[4] = 1.0
            remaining = self.twist_angle - abs(wrap_angle(yaw - self._twist_start))
            action[3] = min(self.twist_rate, 3.0 * remaining + 0.05)
            if remaining <= 0.01:
                self._enter("lift", state)
        if self.phase == "lift":
            action[4] = 1.0
            action[2] = self.lift_speed
        return action
