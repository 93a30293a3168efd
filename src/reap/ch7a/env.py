"""robosuite environments of chapter 7a, made as robomimic's datasets record them.

robomimic stores, in every dataset, the arguments its environment was made with
(``data.attrs["env_args"]``: ``env_name``, ``type`` = 1 for robosuite, ``env_kwargs``), and in
every demonstration the MuJoCo model (``model_file``) and the flattened simulator states.
``make_env`` builds an environment from those arguments, so the generated datasets, the
downloaded ones and the evaluation rollouts all run the same robosuite code.

Images: robosuite renders with OpenGL's bottom-up convention by default; reap switches
robosuite's macro to OpenCV's top-down convention so stored frames are upright.  On a CPU
(Mesa llvmpipe) a frame's cost is mostly MuJoCo's 4x multisampling and its 4096-pixel
shadow map, not the image size; ``fast_render_xml`` turns both off (the scenes' one light
casts no shadow anyway), which nearly doubles the frame rate (``reap benchmark``).
"""

from __future__ import annotations

import copy
import json
import os
import xml.etree.ElementTree as ET

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

# torchvision's models pull in triton, whose LLVM must be loaded before robosuite's numba
# JIT has initialised llvmlite's: in the other order a process that runs robosuite and then
# builds a ResNet18 segfaults while loading libtriton (seen with torch 2.14.1, numba, robosuite
# 1.5.2).  Importing it here, before any robosuite import, fixes the order for every caller.
import torchvision.models  # noqa: E402, F401

ROBOSUITE_ENV_TYPE = 1  # robomimic.envs.env_base.EnvType.ROBOSUITE_TYPE
CAMERAS = ("agentview", "robot0_eye_in_hand")
CONTROL_FREQ = 20


def env_args(env_name: str) -> dict:
    """robomimic's ``env_args`` for a robosuite task, camera-free (cameras are added when rendering)."""
    from robosuite.controllers import load_composite_controller_config

    return {
        "env_name": env_name,
        "type": ROBOSUITE_ENV_TYPE,
        "env_kwargs": {
            "robots": "Panda",
            "controller_configs": load_composite_controller_config(controller="BASIC", robot="Panda"),
            "control_freq": CONTROL_FREQ,
            "reward_shaping": False,
            "ignore_done": True,
            "use_object_obs": True,
            "has_renderer": False,
            "has_offscreen_renderer": False,
            "use_camera_obs": False,
        },
    }


RENDER_QUALITY = {"shadowsize": "0", "offsamples": "0"}


def fast_render_xml(xml: str) -> str:
    """A MuJoCo model whose offscreen rendering skips multisampling and shadow maps."""
    root = ET.fromstring(xml)
    visual = root.find("visual")
    if visual is None:
        visual = ET.SubElement(root, "visual")
    quality = visual.find("quality")
    if quality is None:
        quality = ET.SubElement(visual, "quality")
    quality.attrib.update(RENDER_QUALITY)
    return ET.tostring(root, encoding="unicode")


def make_env(args: dict | str, *, cameras: tuple[str, ...] = (), image_size: int = 84, seed: int | None = None):
    """A robosuite environment from robomimic ``env_args`` (a dict or its JSON).

    ``cameras`` turns on offscreen rendering of those cameras at ``image_size`` squared,
    from the first hard reset on (``seed_reset``, ``reset_to``), which every episode starts
    with: the environment is not reset here, each reset rebuilds the scene and its render
    context, seconds with software rendering.
    """
    import robosuite
    import robosuite.macros

    robosuite.macros.IMAGE_CONVENTION = "opencv"
    args = json.loads(args) if isinstance(args, str) else copy.deepcopy(args)
    kwargs = dict(args["env_kwargs"])
    kwargs.pop("env_name", None)
    if cameras:
        kwargs.update(
            has_offscreen_renderer=True,
            use_camera_obs=True,
            camera_names=list(cameras),
            camera_heights=int(image_size),
            camera_widths=int(image_size),
            camera_depths=False,
        )
    else:
        kwargs.update(has_offscreen_renderer=False, use_camera_obs=False)
    if seed is not None:
        kwargs["seed"] = int(seed)
    env = robosuite.make(args["env_name"], **kwargs)
    if cameras:
        env.set_xml_processor(fast_render_xml)  # applies from the next (hard) reset on
    return env


def seed_reset(env, seed: int) -> dict:
    """Reset ``env`` to the initial state that ``seed`` determines.

    robosuite draws object placements and the robot's joint noise from ``env.rng``, which
    its placement samplers hold by reference; reseeding that generator in place (rather
    than replacing it) reaches all of them, so one seed fixes one episode.
    """
    env.rng.bit_generator.state = np.random.default_rng(int(seed)).bit_generator.state
    return env.reset()


def flat_state(env) -> np.ndarray:
    """The simulator state as robomimic stores it: MuJoCo's (time, qpos, qvel) flattened."""
    return np.asarray(env.sim.get_state().flatten(), dtype=np.float64)


def reset_to(env, model_xml: str | None, state: np.ndarray) -> dict:
    """Put ``env`` in a recorded state, as robomimic's ``EnvRobosuite.reset_to`` does.

    A new ``model_xml`` (another demonstration's scene) is loaded first; then the state is
    set and the simulator forwarded, and the observations of that state are returned.
    """
    if model_xml is not None:
        # reset_from_xml_string builds the sim from the XML and resets it deterministically
        # itself; a hard env.reset() before it (as robomimic's reset_to does) only built and
        # threw away a random scene, about half of each demonstration's load time.
        env.reset_from_xml_string(model_xml)  # robosuite applies its own edit_model_xml, then ours
        env.sim.reset()
    env.sim.set_state_from_flattened(np.asarray(state, dtype=np.float64))
    env.sim.forward()
    return env._get_observations(force_update=True)
