"""Chapter 7a's speed figures: robosuite control steps per second, without and with the two cameras."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from reap.core.benchmark import measure_rate


def _expert_step(env) -> Callable[[], int]:
    """One control step of Lift's scripted expert per call, a new seeded episode when one ends."""
    from reap.ch7a.env import seed_reset
    from reap.ch7a.experts import make_expert

    state = {"episodes": 0, "expert": None}

    def step() -> int:
        if state["expert"] is None or state["expert"].done:
            seed_reset(env, state["episodes"])
            state["expert"] = make_expert("lift", env, np.random.default_rng(state["episodes"]))
            state["episodes"] += 1
        env.step(state["expert"].act(env))
        return 1

    return step


def robosuite_figures(seconds: float, threads: int, image_size: int = 84) -> dict:
    """Lift's control rate (20 Hz OSC steps of the simulator, its scripted expert acting) with no
    camera and with agentview + eye-in-hand rendered at ``image_size`` squared (MuJoCo EGL here)."""
    from reap.ch7a.env import CAMERAS, env_args, make_env

    figures = {}
    for label, cameras in (("no_camera", ()), ("two_cameras", CAMERAS)):
        env = make_env(env_args("Lift"), cameras=cameras, image_size=image_size)
        name = f"ch7a_lift_steps_per_s_{label}" + (f"_{image_size}px" if cameras else "")
        figures[name] = measure_rate(_expert_step(env), seconds)
        env.close()
    return figures


CASES = (robosuite_figures,)
