"""Chapter 6's single expert demonstration: servo to the grasp point, grasp, twist, lift.

"The expert demonstration is accomplished by a controller with full knowledge of the
optimal position for grasping the mushroom" (§6.3).  Here that controller is Eq. 6.4
itself fed with the true grasp point (the oracle), so the demonstration's approach is
what a perfect target-position decoder would do; then a fixed script inflates the
fingers, twists by a quarter turn (the root yields after ~60 degrees, see
`reap.ch6.clusters`), lifts and holds.  Everything is recorded at the control rate, images
included, for the offline predictions of Fig 6.8 and the expert-vs-model rollout of
Fig 6.9 (`expert_demo_rng(seed)` gives the learned policy the same cluster and start).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from reap.ch6.env import GantryPickConfig, GantryPickEnv
from reap.ch6.replay import manipulation_segment
from reap.ch6.servoing import DELTA, K_P, MAX_SERVO_SECONDS, servo_action
from reap.core.seeding import episode_rng

EXPERT_DEMO_INDEX = 0  # the demonstration's episode index under its seed
PHASES = ("servo", "grasp", "twist", "lift", "hold")


@dataclass(frozen=True)
class ManipulationScript:
    """The expert's outrooting sequence; durations in seconds, at the env's control rate."""

    grasp_seconds: float = 1.0  # let the fingers fill (time constant 0.15 s)
    twist_angle: float = math.pi / 2
    twist_rate: float = 1.0  # rad/s
    lift_speed: float = 0.04  # m/s
    lift_seconds: float = 1.5
    hold_seconds: float = 0.5  # still holding after the lift?

    def actions(self, control_hz: float) -> tuple[np.ndarray, list[str]]:
        """(K, 5) actions and the phase of each."""

        def steps(seconds: float) -> int:
            return int(round(seconds * control_hz))

        twist_steps = steps(self.twist_angle / self.twist_rate)
        twist_rate = self.twist_angle / (twist_steps / control_hz) if twist_steps else 0.0
        plan = [
            ("grasp", steps(self.grasp_seconds), (0, 0, 0, 0, 1)),
            ("twist", twist_steps, (0, 0, 0, twist_rate, 1)),
            ("lift", steps(self.lift_seconds), (0, 0, self.lift_speed, 0, 1)),
            ("hold", steps(self.hold_seconds), (0, 0, 0, 0, 1)),
        ]
        actions, phases = [], []
        for phase, count, action in plan:
            actions += [action] * count
            phases += [phase] * count
        return np.asarray(actions, np.float32).reshape(-1, 5), phases


def expert_demo_rng(seed: int) -> np.random.Generator:
    """The generator of the demonstration's episode (cluster, start, drift, light)."""
    return episode_rng(seed, EXPERT_DEMO_INDEX)


def record_expert_demo(
    seed: int,
    *,
    n_mushrooms: int | None = None,
    config: GantryPickConfig | None = None,
    script: ManipulationScript = ManipulationScript(),
    k_p: float = K_P,
    delta: float = DELTA,
    max_servo_seconds: float = MAX_SERVO_SECONDS,
    env: GantryPickEnv | None = None,
) -> dict:
    """Record the expert demonstration of `seed`.

    Returns obs ("rgb" (T, 56, 84, 3) uint8, "z" (T,)), "targets" (T, 3: the true grasp
    point relative to the gripper), "tcp" (T + 1, 3) and "yaw" (T + 1,) with the final
    pose, "actions" (T, 5), "phase" (T,) names, control_hz, servo_steps, success, the
    layout, and "segment": the `ManipulationSegment` cut from it.
    """
    owned = env is None
    env = env or GantryPickEnv(config)
    try:
        options = {"rng": expert_demo_rng(seed)}
        if n_mushrooms is not None:
            options["n_mushrooms"] = int(n_mushrooms)
        obs, info = env.reset(options=options)
        state = info["state"]
        rgb, z, targets, tcp, yaw, actions, phases = [], [], [], [], [], [], []

        def record(action: np.ndarray, phase: str) -> None:
            rgb.append(obs["rgb"])
            z.append(float(obs["z"][0]))
            targets.append(state["target_rel"])
            tcp.append(state["tcp"])
            yaw.append(state["yaw"])
            actions.append(np.asarray(action, np.float32))
            phases.append(phase)

        max_steps = int(round(max_servo_seconds * env.config.control_hz))
        for _ in range(max_steps):
            action, stop = servo_action(state["target_rel"], state["yaw"], k_p, delta, env.config.max_speed)
            if stop:
                break
            record(action, "servo")
            obs, _, _, _, info = env.step(action)
            state = info["state"]
        else:
            raise RuntimeError(f"expert demo {seed}: the oracle servo did not converge in {max_servo_seconds} s")
        servo_steps = len(actions)
        script_actions, script_phases = script.actions(env.config.control_hz)
        for action, phase in zip(script_actions, script_phases):
            record(action, phase)
            obs, _, _, _, info = env.step(action)
            state = info["state"]
        tcp.append(state["tcp"])
        yaw.append(state["yaw"])
        demo = {
            "obs": {"rgb": np.asarray(rgb, np.uint8), "z": np.asarray(z, np.float32)},
            "targets": np.asarray(targets, np.float32),
            "tcp": np.asarray(tcp, np.float32),
            "yaw": np.asarray(yaw, np.float64),
            "actions": np.asarray(actions, np.float32),
            "phase": np.asarray(phases),
            "control_hz": float(env.config.control_hz),
            "servo_steps": servo_steps,
            "success": bool(state["success"]),
            "seed": int(seed),
            "layout": env.layout.to_dict(),
            "n_mushrooms": env.layout.n_mushrooms,
        }
    finally:
        if owned:
            env.close()
    demo["segment"] = manipulation_segment(demo)
    return demo
