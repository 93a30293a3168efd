"""The manipulation part of chapter 6's one expert demonstration: cut it out, replay it.

The thesis learns only the servoing; "the grasping, twisting and lifting motion
combination ... is replicated directly from a single expert demonstration" and the two
are separated "by simply cutting the trajectory at the point where the yaw angle of
the gripper starts changing" (§6.3).  On the real robot the grasp is the inflation of
the fingers, which does not move the gripper, so the cut at the first yaw change leaves
the grasp on the servoing side of the cut in the gripper's x, y, z, yaw trajectory
while the valve command that starts it has already been given.  Here the recorded
actions include the valve, so the cut is moved back from the first yaw change over the
steps in which the gripper was held still: the segment starts where the manipulation
begins (the grasp) and contains grasp, twist and lift.  `yaw_change_index` keeps the
thesis's own cut point for the figures.

Replay is open loop: the segment's actions (velocities, the valve) are applied from
wherever servoing stopped, as the thesis does after its 1 mm stopping rule.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

YAW_EPS = 1e-3  # rad: a yaw change smaller than this is noise of the twist servo
ACTION_DIM = 5


@dataclass
class ManipulationSegment:
    """The replayed actions and where they were cut from."""

    actions: np.ndarray  # (K, 5): v_x, v_y, v_z, omega_yaw, valve
    control_hz: float
    cut_index: int  # first demo step of the segment (the grasp)
    yaw_change_index: int  # first demo step whose action turns the gripper (the thesis's cut)

    def to_dict(self) -> dict:
        return {
            "actions": self.actions.tolist(),
            "control_hz": self.control_hz,
            "cut_index": self.cut_index,
            "yaw_change_index": self.yaw_change_index,
        }

    @classmethod
    def from_dict(cls, data: dict) -> ManipulationSegment:
        return cls(
            np.asarray(data["actions"], np.float32).reshape(-1, ACTION_DIM),
            float(data["control_hz"]),
            int(data["cut_index"]),
            int(data["yaw_change_index"]),
        )


def yaw_change_index(yaw: np.ndarray, eps: float = YAW_EPS) -> int:
    """First step t whose action changes the yaw: |yaw[t+1] - yaw[0]| > eps.

    `yaw` has one entry per observation, the final one included (T + 1 for T actions).
    """
    yaw = np.unwrap(np.asarray(yaw, float))
    moved = np.nonzero(np.abs(yaw[1:] - yaw[0]) > eps)[0]
    if not len(moved):
        raise ValueError("the yaw never changes: this demonstration has no twist to cut at")
    return int(moved[0])


def cut_index(actions: np.ndarray, yaw: np.ndarray, eps: float = YAW_EPS) -> tuple[int, int]:
    """(cut, yaw change): the yaw-change step, moved back over the held-still steps before it."""
    actions = np.asarray(actions, float)
    turn = yaw_change_index(yaw, eps)
    cut = turn
    while cut > 0 and not np.any(actions[cut - 1, :3]):
        cut -= 1
    return cut, turn


def manipulation_segment(demo: dict) -> ManipulationSegment:
    """The grasp-twist-lift part of an expert demonstration (see the module docstring).

    `demo` needs "actions" (T, 5), "yaw" (T + 1,) and "control_hz", as recorded by
    `reap.ch6.expert.record_expert_demo`.
    """
    cut, turn = cut_index(demo["actions"], demo["yaw"])
    return ManipulationSegment(np.asarray(demo["actions"][cut:], np.float32), float(demo["control_hz"]), cut, turn)


def replay(env, segment: ManipulationSegment, *, trace: bool = True) -> dict:
    """Apply the segment's actions open loop; report whether the target is still held after the lift."""
    if abs(env.config.control_hz - segment.control_hz) > 1e-9:
        raise ValueError(f"segment recorded at {segment.control_hz} Hz, env runs at {env.config.control_hz} Hz")
    rows = []
    state = env.state()
    for action in segment.actions:
        _, _, _, _, info = env.step(action)
        state = info["state"]
        if trace:
            rows.append(
                (
                    state["time"],
                    *state["tcp"],
                    state["yaw"],
                    state["pressure"],
                    float(state["rooted"]),
                    float(state["held"]),
                    state["lifted"],
                )
            )
    out = {
        "success": bool(state["success"]),
        "outrooted": not state["rooted"],
        "held": bool(state["held"]),
        "lifted": float(state["lifted"]),
        "steps": len(segment.actions),
    }
    if trace:
        table = np.asarray(rows, np.float64).reshape(-1, 9)
        out["trace"] = {
            key: table[:, i]
            for i, key in enumerate(("t", "x", "y", "z", "yaw", "pressure", "rooted", "held", "lifted"))
        }
    return out
