"""Chapter 7b's scenes: several mock-ups on their own roots in chapter 5's simulator."""

import numpy as np
import pytest

from reap.ch7b.scene import MISSED, PICKED, WRONG, GoalSceneConfig, goal_outcome, sample_goal_layout
from reap.sims.xarm.expert import PickExpert
from reap.sims.xarm.pick import IMAGE_HEIGHT, IMAGE_WIDTH, XArmPickConfig, XArmPickEnv


def _layouts(seeds):
    return [sample_goal_layout(XArmPickConfig(), GoalSceneConfig(), np.random.default_rng(s)) for s in seeds]


def test_layouts_are_seeded_and_keep_the_mockups_apart():
    scene = GoalSceneConfig()
    first, again = _layouts(range(20)), _layouts(range(20))
    for a, b in zip(first, again):
        assert a.target_xy == b.target_xy and a.neighbours == b.neighbours
        np.testing.assert_array_equal(a.start_pos, b.start_pos)
        stems = [np.asarray(a.target_xy)] + [np.asarray(n.xy) for n in a.neighbours]
        assert len(stems) == scene.mockups
        gaps = [np.linalg.norm(p - q) for i, p in enumerate(stems) for q in stems[i + 1 :]]
        assert min(gaps) >= scene.min_spacing
    assert len({a.target_xy for a in first}) == 20  # the target moves from scene to scene
    with pytest.raises(ValueError, match="min_spacing"):
        GoalSceneConfig(min_spacing=0.2)


def test_every_mockup_is_in_view_at_the_start():
    env = XArmPickEnv(render_images=False)
    try:
        for layout in _layouts(range(10)):
            _, info = env.reset(options={"layout": layout})
            caps = info["state"]["caps"]
            assert caps.shape == (3, 3) and info["state"]["picked_mockup"] is None
            for cap in caps:
                u, v = env.project(cap)
                assert 0 <= u < IMAGE_WIDTH and 0 <= v < IMAGE_HEIGHT
            np.testing.assert_allclose(caps[0], info["state"]["cap_centre"])  # the target comes first
    finally:
        env.close()


def _expert_episode(env, layout, aim: int) -> tuple[str, bool, int]:
    """The chapter-5 expert sent to mock-up ``aim`` (0: the target) at 10 Hz."""
    expert = PickExpert()
    _, info = env.reset(options={"layout": layout, "control_hz": 10.0})
    steps, done = 0, False
    while not done and steps < 400:
        state = info["state"]
        _, _, terminated, truncated, info = env.step(expert.act({**state, "cap_centre": state["caps"][aim]}))
        steps, done = steps + 1, terminated or truncated
    return goal_outcome(env), info["success"], steps


def test_the_expert_picks_the_target_among_its_neighbours_and_picking_another_is_the_wrong_mushroom():
    env = XArmPickEnv(render_images=False)
    try:
        layout = _layouts([1])[0]
        outcome, success, steps = _expert_episode(env, layout, aim=0)
        assert (outcome, success) == (PICKED, True)
        assert all(p.rooted for p in env.placed[1:])  # the neighbours stay on their roots
        outcome, success, wrong_steps = _expert_episode(env, layout, aim=1)
        assert (outcome, success) == (WRONG, False)
        assert wrong_steps < 299  # a wrong pick ends the trial, it does not wait for the timeout
        assert env.placed[0].rooted and not env.placed[1].rooted
        env.reset(options={"layout": layout})
        assert goal_outcome(env) == MISSED
    finally:
        env.close()


def test_chapter_5s_scene_is_still_one_mockup():
    env = XArmPickEnv(render_images=False)
    try:
        _, info = env.reset(options={"rng": np.random.default_rng(0), "mockup_id": 2})
        assert len(env.placed) == 1 and "caps" not in info["state"]
        with pytest.raises(ValueError, match="unknown mock-up"):
            env.reset(options={"rng": np.random.default_rng(0), "mockup_id": 9})
    finally:
        env.close()
