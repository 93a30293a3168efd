"""The chapter-5 analogue: the adhesive root's physics per mock-up, shapes, rates, trials."""

import math

import numpy as np
import pytest

from reap.ch5.rollout import evaluation_trials, rollout_ch5, trial_mockup
from reap.core.rollout import run_episode
from reap.core.seeding import episode_rng
from reap.sims.xarm.expert import PickExpert
from reap.sims.xarm.mockups import (
    HELD_OUT_MOCKUP,
    MOCKUPS,
    TRAIN_MOCKUPS,
    AdhesiveBond,
    grip_pull_capacity,
    grip_twist_capacity,
)
from reap.sims.xarm.pick import XArmPickConfig, XArmPickEnv, gripper_to_world, hold_physics_steps, world_to_gripper


@pytest.fixture(scope="module")
def env():
    environment = XArmPickEnv(XArmPickConfig(), render_images=False)
    yield environment
    environment.close()


@pytest.fixture(scope="module")
def short_env():
    """Long enough to grasp and lift well clear of the slip (which happens at ~10 s)."""
    environment = XArmPickEnv(XArmPickConfig(max_seconds=16.0), render_images=False)
    yield environment
    environment.close()


def _expert_episode(env, mockup_id, twist_angle, index=0, **expert_kwargs):
    expert = PickExpert(twist_angle=twist_angle, **expert_kwargs)
    peak = {"grip_force": 0.0}

    def controller(_obs, state):
        peak["grip_force"] = max(peak["grip_force"], state["grip_force"])
        return expert.act(state)

    episode = run_episode(
        env,
        controller,
        episode_rng(321, index),
        record_images=False,
        reset_options={"mockup_id": mockup_id, "control_hz": 30.0},
        obs_keys=(),
        state_keys=("time", "ee_pos", "cap_centre"),
        outcome=lambda e: {"bond_broken": not e.rooted, "seconds": e.elapsed},
    )
    return episode, expert, peak["grip_force"]


def test_the_bond_is_calibrated_against_a_5N_grip():
    """Undamaged, the bond holds more pull than 5 N pads can pass on; twisting it is easy."""
    bond = AdhesiveBond()
    for geometry in MOCKUPS.values():
        assert bond.pull_hold(0.0) > 2.0 * grip_pull_capacity(5.0, geometry)
        assert bond.twist_yield_torque < 0.5 * grip_twist_capacity(5.0, geometry)
    assert bond.pull_hold(bond.damage(bond.twist_break_angle)) == 0.0
    assert PickExpert().twist_angle > bond.twist_break_angle


def test_five_mockups_four_for_training():
    assert sorted(MOCKUPS) == [1, 2, 3, 4, 5] and TRAIN_MOCKUPS == (1, 2, 3, 4) and HELD_OUT_MOCKUP == 5
    shapes = {(g.stem_length, g.cap_radius, g.cap_height, g.tilt) for g in MOCKUPS.values()}
    assert len(shapes) == 5
    assert MOCKUPS[5].stem_length > max(MOCKUPS[m].stem_length for m in TRAIN_MOCKUPS)
    assert MOCKUPS[5].cap_shape not in {MOCKUPS[m].cap_shape for m in TRAIN_MOCKUPS}


@pytest.mark.parametrize("mockup_id", sorted(MOCKUPS))
def test_lifting_alone_slips(short_env, mockup_id):
    """Fig 5.4: grasp at the 5 N limit and pull straight up; the mock-up stays rooted."""
    episode, expert, peak_force = _expert_episode(short_env, mockup_id, twist_angle=0.0)
    state = episode["final_state"]
    assert expert.phase == "lift" and state["ee_pos"][2] > 0.15  # it grasped and pulled well up
    assert 4.5 < peak_force < 6.0  # a real squeeze, at the limit
    assert not episode["success"] and not episode["bond_broken"] and state["bond_intact"]
    assert not state["held"] and state["grip_force"] == 0.0  # slipped out of the pads
    assert state["cap_centre"][2] < episode["obs"]["cap_centre"][0, 2] + 0.005  # still standing on the table


@pytest.mark.parametrize("mockup_id", sorted(MOCKUPS))
def test_twisting_then_lifting_succeeds(env, mockup_id):
    """Fig 5.5: twist first, then lift: bond broken, held above 260 mm within 30 s."""
    episode, _, _ = _expert_episode(env, mockup_id, twist_angle=math.radians(45.0), index=1)
    state = episode["final_state"]
    assert episode["success"] and episode["bond_broken"]
    assert state["ee_pos"][2] > 0.26 and state["held"] and state["time"] < 30.0
    assert state["cap_centre"][2] > 0.2  # the mock-up came up with the gripper
    if mockup_id in TRAIN_MOCKUPS:
        assert 17.0 <= state["time"] <= 20.5  # the thesis's 17-20 s demonstrations


def test_the_slip_is_the_force_limits_doing():
    """With a 15 N grip (24 N of friction) lifting alone pulls the bond off."""
    strong = XArmPickEnv(XArmPickConfig(grip_force_limit=15.0, max_seconds=16.0), render_images=False)
    episode, _, _ = _expert_episode(strong, 2, twist_angle=0.0)
    strong.close()
    assert episode["bond_broken"]


def test_observation_and_action_shapes():
    env = XArmPickEnv(XArmPickConfig())
    obs, info = env.reset(options={"rng": episode_rng(0, 0), "mockup_id": 3})
    assert env.action_space.shape == (5,)
    assert obs["rgb"].shape == (56, 84, 3) and obs["rgb"].dtype == np.uint8
    assert obs["ee_pos"].shape == (3,) and obs["ee_yaw"].shape == (1,) and obs["grip"].shape == (1,)
    assert env.observation_space.contains(obs)
    assert obs["rgb"].std() > 5  # a real picture
    assert obs["ee_pos"][2] == pytest.approx(0.28, abs=1e-3)  # the fixed start height
    obs, *_ = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs)
    env.close()


def test_close_trigger_is_thresholded_at_one_half(env):
    env.reset(options={"rng": episode_rng(0, 1)})
    env.step([0, 0, 0, 0, 0.49])
    assert not env.closed
    env.step([0, 0, 0, 0, 0.51])
    assert env.closed


@pytest.mark.parametrize("record_hz", [30, 33, 36, 39])
def test_k_recorded_steps_span_exactly_one_control_step(record_hz):
    k = record_hz // 3
    for start in range(0, 3 * k, k):
        assert sum(hold_physics_steps(i, 240, record_hz) for i in range(start, start + k)) == 80


def test_gripper_frame_velocity_round_trips():
    rng = np.random.default_rng(0)
    for _ in range(20):
        v, yaw = rng.normal(size=3), rng.uniform(-4, 4)
        np.testing.assert_allclose(world_to_gripper(gripper_to_world(v, yaw), yaw), v, atol=1e-12)
        assert gripper_to_world(v, yaw)[2] == v[2]  # vertical speed does not turn
    np.testing.assert_allclose(gripper_to_world([1.0, 0.0], np.pi / 2), [0.0, 1.0], atol=1e-12)


def test_sideways_action_follows_the_gripper_yaw(env):
    """A gripper turned by 90 degrees moves along world +y when told to move along its own x."""
    env.reset(options={"rng": episode_rng(0, 3), "control_hz": 3.0})
    for _ in range(6):  # turn by 90 degrees on the spot (1/3 s at pi/4 rad/s each)
        env.step([0, 0, 0, np.pi / 4, 0.0])
    assert env.target_yaw == pytest.approx(np.pi / 2, abs=1e-9)
    start = env.target_pos.copy()
    env.step([0.03, 0.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(env.target_pos - start, [0.0, 0.01, 0.0], atol=1e-9)


def test_an_action_is_held_for_one_control_period(env):
    env.reset(options={"rng": episode_rng(0, 2), "control_hz": 3.0})
    start, yaw = env.target_pos.copy(), env.target_yaw
    _, _, _, _, info = env.step([0.03, -0.03, -0.06, 0.3, 0.0])
    assert info["duration"] == pytest.approx(1 / 3)
    # v_x, v_y in the gripper frame, turned by the commanded yaw at every physics step
    dt = 1 / 240
    expected = sum(gripper_to_world([0.03, -0.03, -0.06], yaw + 0.3 * dt * k) * dt for k in range(80))
    np.testing.assert_allclose(env.target_pos - start, expected, atol=1e-9)
    assert np.linalg.norm(expected[:2] - [0.01, -0.01]) > 1e-4  # the turn matters
    assert env.target_yaw - yaw == pytest.approx(0.1)
    assert np.linalg.norm(info["state"]["ee_pos"] - env.target_pos) < 0.002  # the arm tracks it


def test_start_layout_follows_the_thesis(env):
    config = env.config
    yaws = []
    for index in range(6):
        env.reset(options={"rng": episode_rng(4, index), "mockup_id": 2})
        lay = env.layout
        assert np.all(np.abs(lay.start_pos[:2] - np.asarray(config.mockup_xy)) <= 0.06)  # 120 mm square
        assert lay.start_pos[2] == config.start_height and lay.start_yaw == 0.0
        yaws.append(lay.mockup_yaw)
    assert np.ptp(yaws) > 1.0  # random mock-up yaw


def test_same_generator_same_trial():
    env = XArmPickEnv(XArmPickConfig())
    first, _ = env.reset(options={"rng": episode_rng(5, 2), "mockup_id": 4})
    second, _ = env.reset(options={"rng": episode_rng(5, 2), "mockup_id": 4})
    other, _ = env.reset(options={"rng": episode_rng(5, 3), "mockup_id": 4})
    np.testing.assert_array_equal(first["rgb"], second["rgb"])
    assert not np.array_equal(first["rgb"], other["rgb"])
    env.close()


def test_evaluation_trials_are_a_pure_function_of_seed_and_index():
    trials = evaluation_trials(77, 50)
    assert [sum(t.mockup_id == m for t in trials) for m in sorted(MOCKUPS)] == [10] * 5
    again = evaluation_trials(77, 10)
    for a, b in zip(trials[:10], again):
        assert a.mockup_id == b.mockup_id == trial_mockup(a.index)
        np.testing.assert_array_equal(a.rng.random(4), b.rng.random(4))


def test_rollout_returns_the_figure_trace():
    calls = []

    class Still:
        def reset(self):
            calls.append("reset")

        def __call__(self, obs):
            assert obs["rgb"].shape == (56, 84, 3)
            return np.zeros(5, np.float32)

    result = rollout_ch5(Still(), 5, episode_rng(1, 0), max_seconds=2.0)
    assert calls == ["reset"]
    assert not result["success"] and result["steps"] == 6  # 2 s at 3 Hz
    trace = result["trace"]
    assert set(trace) == {"t", "x", "y", "z", "yaw", "close"}
    assert all(len(v) == 7 for v in trace.values())  # 6 steps and the final state
    np.testing.assert_allclose(np.diff(trace["t"]), 1 / 3, atol=1e-5)


def test_the_expert_arrives_at_the_grasp_height_instead_of_creeping_up(short_env):
    """Until the step at which it closes, the descending expert moves at least min_speed,
    so the recorded frames just before the close are not near-copies of the closing one."""
    expert = PickExpert()
    phases, speeds = [], []

    def controller(_obs, state):
        action = expert.act(state)
        phases.append(expert.phase)
        speeds.append(float(np.linalg.norm(action[:3])))
        return action

    run_episode(
        short_env,
        controller,
        episode_rng(321, 7),
        record_images=False,
        reset_options={"mockup_id": 2, "control_hz": 30.0},
        obs_keys=(),
        state_keys=("time",),
        outcome=lambda e: {},
    )
    descent = [s for p, s in zip(phases, speeds) if p == "descend"]
    assert len(descent) > 30 and "close" in phases
    # every descending step but the last (capped so as not to step past the target) is at the floor or above
    assert min(descent[:-1]) >= expert.min_speed - 1e-9
