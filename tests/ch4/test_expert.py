"""The scripted expert's labels are ones an image-only agent can learn."""

import math

from reap.ch4.env import EnvConfig, MushroomPickEnv
from reap.ch4.expert import ScriptedExpert
from reap.ch4.rollout import run_episode
from reap.core.seeding import episode_rng


def _twist(index: int) -> tuple[float, float, bool]:
    """(start yaw, yaw when the expert stops twisting, success) of one expert episode."""
    env = MushroomPickEnv(EnvConfig(), render_images=False)
    expert = ScriptedExpert(max_linear_speed=env.config.max_linear_speed, grasp_force=env.config.finger_force_limit)
    record = {}

    def control(obs, state):
        before = expert.phase
        action = expert.act(state)
        if before == "twist" and expert.phase == "pull":
            record["end"] = state["ee_yaw"]
        return action

    try:
        episode = run_episode(env, control, episode_rng(4242, index), record_images=False)
    finally:
        env.close()
    return expert._twist_start, record["end"], episode["success"]


def test_the_twist_ends_at_one_world_yaw_whatever_the_start():
    # The image shows where the gripper points now, not where it started: a twist that
    # stopped a fixed angle past a random start would be a label the image cannot explain.
    runs = [_twist(i) for i in range(8)]
    starts = [start for start, _, _ in runs]
    assert max(starts) - min(starts) > 0.2  # the starts do differ
    ends = [end for _, end, _ in runs]
    assert max(ends) - min(ends) < 0.05
    assert all(start - end >= math.pi / 2 - 0.05 for start, end, _ in runs)  # still enough to outroot
    assert all(success for _, _, success in runs)
