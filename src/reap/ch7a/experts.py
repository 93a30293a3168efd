"""Scripted experts for Lift, Can and Square: waypoints on the objects' poses, through OSC.

robomimic's proficient-human demonstrations cannot be downloaded everywhere; where they
cannot, reap records demonstrations of the same tasks from these experts instead, with the
same controller (OSC_POSE, delta actions at 20 Hz: 3-D position, 3-D axis-angle rotation,
gripper) and the same 7-D action layout, so everything downstream is shared.

Each expert is a sequence of phases.  A phase names a target for the gripper site (a
function of the simulator state, so targets follow the objects), a gripper command, a
yaw to turn to, and when it ends (target reached, or a number of steps).  Actions are
proportional steps towards the target, limited to ``max_step`` metres per control step,
so the motion keeps about the pace of robomimic's human operators (Lift in ~100
steps) rather than jumping.

The experts see the simulator's ground truth (object poses); the policies trained on
their demonstrations see only the cameras and proprioception.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

POS_SCALE = 0.05  # m per unit of position action (robosuite's OSC_POSE output_max)
ROT_SCALE = 0.5  # rad per unit of rotation action
OPEN, CLOSE = -1.0, 1.0


@dataclass
class Phase:
    name: str
    target: Callable[[object], np.ndarray]  # env -> (3,) world position of the gripper site
    grip: float
    yaw: Callable[[object], float] | None = None  # env -> the world yaw to turn the gripper to
    tolerance: float = 0.01  # m: the phase ends once the site is this close (and turned)
    steps: int | None = None  # or after exactly this many steps, reached or not
    timeout: int = 150  # steps after which a phase that cannot reach its target gives up
    max_step: float = 0.04  # m of OSC goal offset per control step (the arm covers about a quarter of it)


def _wrap(angle: float, period: float) -> float:
    """``angle`` wrapped to [-period/2, period/2)."""
    return (angle + period / 2) % period - period / 2


def body_pos(env, body: str) -> np.ndarray:
    return np.array(env.sim.data.body_xpos[env.sim.model.body_name2id(body)])


def body_yaw(env, body: str) -> float:
    m = env.sim.data.body_xmat[env.sim.model.body_name2id(body)].reshape(3, 3)
    return math.atan2(m[1, 0], m[0, 0])


def site_pos(env, site: str) -> np.ndarray:
    return np.array(env.sim.data.site_xpos[env.sim.model.site_name2id(site)])


def gripper_site(env) -> str:
    return env.robots[0].gripper["right"].important_sites["grip_site"]


def gripper_yaw(env) -> float:
    m = env.sim.data.site_xmat[env.sim.model.site_name2id(gripper_site(env))].reshape(3, 3)
    return math.atan2(m[1, 0], m[0, 0])


class WaypointExpert:
    """Runs a list of phases; ``act(env)`` gives the next 7-D action, ``done`` when all have run."""

    def __init__(self, phases: list[Phase], yaw_period: float = math.pi):
        self.phases, self.yaw_period = phases, yaw_period
        self.index, self.count = 0, 0
        self.frozen: dict[int, np.ndarray] = {}

    @property
    def done(self) -> bool:
        return self.index >= len(self.phases)

    @property
    def phase(self) -> str:
        return self.phases[min(self.index, len(self.phases) - 1)].name

    def act(self, env) -> np.ndarray:
        action = np.zeros(7)
        if self.done:
            action[6] = self.phases[-1].grip
            return action
        phase = self.phases[self.index]
        here = site_pos(env, gripper_site(env))
        error = phase.target(env) - here
        step = error if np.linalg.norm(error) <= phase.max_step else error / np.linalg.norm(error) * phase.max_step
        action[:3] = np.clip(step / POS_SCALE, -1.0, 1.0)
        yaw_error = 0.0
        if phase.yaw is not None:
            yaw_error = _wrap(phase.yaw(env) - gripper_yaw(env), self.yaw_period)
            action[5] = np.clip(yaw_error / ROT_SCALE, -0.3, 0.3)
        action[6] = phase.grip
        self.count += 1
        reached = np.linalg.norm(error) < phase.tolerance and abs(yaw_error) < 0.05
        if phase.steps is not None:
            finished = self.count >= phase.steps
        else:
            finished = reached or self.count >= phase.timeout
        if finished:
            self.index, self.count = self.index + 1, 0
        return action


def _held(fn: Callable[[object], np.ndarray]) -> Callable[[object], np.ndarray]:
    """A target fixed at its value when first asked for (e.g. where the object was grasped)."""
    memo: list[np.ndarray] = []

    def target(env) -> np.ndarray:
        if not memo:
            memo.append(np.array(fn(env)))
        return memo[0]

    return target


def lift_expert(env, rng: np.random.Generator) -> WaypointExpert:
    """Above the cube, down, close, lift 15 cm.  The cube's yaw is matched modulo 90 degrees."""
    cube = "cube_main"
    yaw = lambda e: body_yaw(e, cube)  # noqa: E731
    jitter = rng.uniform(-0.004, 0.004, 3) * np.array([1, 1, 0])
    phases = [
        Phase("above", lambda e: body_pos(e, cube) + [0, 0, 0.08] + jitter, OPEN, yaw, tolerance=0.015),
        Phase("descend", lambda e: body_pos(e, cube) + jitter, OPEN, yaw, tolerance=0.006, max_step=0.02),
        Phase("close", _held(lambda e: site_pos(e, gripper_site(e))), CLOSE, steps=12),
        Phase("lift", _held(lambda e: site_pos(e, gripper_site(e)) + [0, 0, 0.15]), CLOSE, steps=40),
    ]
    return WaypointExpert(phases, yaw_period=math.pi / 2)


def can_expert(env, rng: np.random.Generator) -> WaypointExpert:
    """Above the can, down, close, up over the bins, across to the can's bin, down, open, away."""
    can = "Can_main"
    bin_xy = np.array(env.target_bin_placements[env.object_id][:2])
    carry_z = float(env.bin2_pos[2]) + 0.25
    jitter = rng.uniform(-0.004, 0.004, 3) * np.array([1, 1, 0])
    phases = [
        Phase("above", lambda e: body_pos(e, can) + [0, 0, 0.08] + jitter, OPEN, tolerance=0.015),
        # The fingertips reach the bin's floor before the site reaches the can's centre.
        Phase("descend", lambda e: body_pos(e, can) + [0, 0, 0.015] + jitter, OPEN, tolerance=0.008, max_step=0.02),
        Phase("close", _held(lambda e: site_pos(e, gripper_site(e))), CLOSE, steps=12),
        Phase("up", _held(lambda e: np.r_[site_pos(e, gripper_site(e))[:2], carry_z]), CLOSE, tolerance=0.02),
        Phase("across", lambda e: np.r_[bin_xy, carry_z], CLOSE, tolerance=0.015),
        Phase("lower", lambda e: np.r_[bin_xy, carry_z - 0.1], CLOSE, tolerance=0.015),
        Phase("open", _held(lambda e: site_pos(e, gripper_site(e))), OPEN, steps=10),
        Phase("away", _held(lambda e: site_pos(e, gripper_site(e)) + [0, 0, 0.12]), OPEN, steps=25),
    ]
    return WaypointExpert(phases)


def square_expert(env, rng: np.random.Generator) -> WaypointExpert:
    """Grasp the nut's handle across its bar, lift, turn the nut square to the peg while
    carrying its centre over it, lower it over the peg, open, away."""
    nut, handle = "SquareNut_main", "SquareNut_handle_site"
    peg = np.array(env.sim.data.body_xpos[env.peg1_body_id])
    table_z = float(env.table_offset[2])
    carry_z = table_z + 0.2
    grasp_yaw = lambda e: body_yaw(e, nut) + math.pi / 2  # noqa: E731  the pads close across the handle's bar

    def square_up(e) -> float:  # the gripper yaw that turns the held nut to the peg's orientation
        return gripper_yaw(e) - _wrap(body_yaw(e, nut) - body_yaw(e, "peg1"), math.pi / 2)

    def over_peg(z: float):  # the gripper position that puts the held nut's centre above the peg
        return lambda e: np.r_[peg[:2] + site_pos(e, gripper_site(e))[:2] - body_pos(e, nut)[:2], z]

    phases = [
        Phase("above", lambda e: site_pos(e, handle) + [0, 0, 0.08], OPEN, grasp_yaw, tolerance=0.012),
        Phase("descend", lambda e: site_pos(e, handle), OPEN, grasp_yaw, tolerance=0.005, max_step=0.02),
        Phase("close", _held(lambda e: site_pos(e, gripper_site(e))), CLOSE, steps=12),
        Phase("up", _held(lambda e: np.r_[site_pos(e, gripper_site(e))[:2], carry_z]), CLOSE, tolerance=0.02),
        Phase("across", over_peg(carry_z), CLOSE, square_up, tolerance=0.005, max_step=0.03),
        Phase("lower", over_peg(table_z + 0.03), CLOSE, square_up, tolerance=0.01, max_step=0.01, timeout=80),
        Phase("open", _held(lambda e: site_pos(e, gripper_site(e))), OPEN, steps=10),
        Phase("away", _held(lambda e: site_pos(e, gripper_site(e)) + [0, 0, 0.12]), OPEN, steps=25),
    ]
    return WaypointExpert(phases)


EXPERTS = {"lift": lift_expert, "can": can_expert, "square": square_expert}


def make_expert(task: str, env, rng: np.random.Generator) -> WaypointExpert:
    try:
        return EXPERTS[task](env, rng)
    except KeyError:
        raise ValueError(f"no scripted expert for chapter-7a task {task!r} (one of {', '.join(EXPERTS)})") from None
