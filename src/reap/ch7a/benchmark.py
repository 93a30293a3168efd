"""Chapter 7a's speed figures: robosuite control steps per second, without and with the two cameras."""

from __future__ import annotations

import time

import numpy as np


def robosuite_figures(seconds: float, threads: int, image_size: int = 84) -> dict:
    """Lift's control rate (20 Hz OSC steps of the simulator) with no camera and with
    agentview + eye-in-hand rendered at ``image_size`` squared (MuJoCo EGL on this machine)."""
    from reap.ch7a.env import CAMERAS, env_args, make_env, seed_reset
    from reap.ch7a.experts import make_expert

    figures = {}
    for label, cameras in (("no_camera", ()), ("two_cameras", CAMERAS)):
        env = make_env(env_args("Lift"), cameras=cameras, image_size=image_size)
        seed_reset(env, 0)
        expert = make_expert("lift", env, np.random.default_rng(0))
        steps, start = 0, time.perf_counter()
        while time.perf_counter() - start < seconds or steps < 5:
            env.step(expert.act(env))
            steps += 1
            if expert.done:
                seed_reset(env, steps)
                expert = make_expert("lift", env, np.random.default_rng(steps))
        figures[f"ch7a_lift_steps_per_s_{label}" + (f"_{image_size}px" if cameras else "")] = steps / (
            time.perf_counter() - start
        )
        env.close()
    return figures


CASES = (robosuite_figures,)
