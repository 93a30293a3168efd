"""Chapter 6's controller (Eq. 6.4), its rollout and the shared trials."""

import numpy as np
import pytest

from reap.ch6.replay import cut_index, manipulation_segment
from reap.ch6.servoing import (
    DELTA,
    K_P,
    ObservationHistory,
    OraclePredictor,
    classify_failure,
    evaluation_trials,
    run_trials,
    servo_action,
    servo_rollout,
    servo_velocity,
)


def test_eq_6_4_moves_by_kp_times_the_prediction_until_within_delta():
    assert DELTA == 0.001
    g = np.array([0.0006, -0.0006, 0.0005])  # |g| = 0.99 mm
    velocity, stop = servo_velocity(g)
    assert stop and not velocity.any()
    g = np.array([0.0006, -0.0006, 0.00055])  # |g| = 1.017 mm: keep moving
    velocity, stop = servo_velocity(g)
    assert not stop
    np.testing.assert_allclose(velocity, K_P * g)
    # Saturation scales the whole vector: the direction of Eq. 6.4 is kept.
    velocity, _ = servo_velocity(np.array([0.2, 0.0, -0.1]), max_speed=0.06)
    np.testing.assert_allclose(velocity, [0.06, 0.0, -0.03])
    # The prediction is in the gripper frame; the action is in the world frame.
    action, _ = servo_action(np.array([0.01, 0.0, 0.0]), yaw=np.pi / 2)
    np.testing.assert_allclose(action[:3], [0.0, K_P * 0.01, 0.0], atol=1e-9)
    assert action[3] == 0.0 and action[4] == 0.0


def test_history_pads_with_the_first_frame_then_slides():
    history = ObservationHistory(5)
    frame = lambda k: {"rgb": np.full((56, 84, 3), k, np.uint8), "z": np.array([0.1 * k], np.float32)}  # noqa: E731
    history.push(frame(1))
    images, z = history.arrays()
    assert images.shape == (5, 56, 84, 3) and np.all(images == 1) and np.allclose(z, 0.1)
    for k in (2, 3, 4, 5, 6, 7):
        history.push(frame(k))
    images, z = history.arrays()
    assert [int(i[0, 0, 0]) for i in images] == [3, 4, 5, 6, 7] and np.allclose(z, [0.3, 0.4, 0.5, 0.6, 0.7])


def test_a_perfect_predictor_stops_within_delta(env, segment):
    trial = evaluation_trials(21, 1)[0]
    seen = []

    def oracle(images, z):
        assert images.shape == (5, 56, 84, 3) and z.shape == (5,)
        seen.append(float(z[-1]))
        return env.target_rel()

    result = servo_rollout(oracle, env, trial.rng, segment=segment, n_mushrooms=trial.n_mushrooms)
    assert result["stopped"] and result["servo_steps"] > 10
    final = result["trace"]["target_rel"][-1]
    assert np.linalg.norm(final) < DELTA
    assert np.hypot(*final[:2]) == pytest.approx(result["xy_error"]) and -final[2] == pytest.approx(result["z_error"])
    # It kept moving while the prediction was beyond delta: every earlier step was a move.
    norms = np.linalg.norm(result["trace"]["prediction"][:-1], axis=1)
    assert np.all(norms >= DELTA) and np.all(np.linalg.norm(np.diff(result["trace"]["tcp"], axis=0), axis=1) > 0)
    assert seen[-1] == pytest.approx(result["trace"]["tcp"][-1, 2], abs=1e-6)


def test_a_predictor_that_never_comes_within_delta_keeps_moving(env, segment):
    trial = evaluation_trials(21, 1)[0]
    constant = np.array([0.0, 0.0, -0.002])  # always 2 mm below: the gripper sinks at K_p * 2 mm/s
    result = servo_rollout(
        lambda images, z: constant,
        env,
        trial.rng,
        segment=segment,
        n_mushrooms=trial.n_mushrooms,
        max_servo_seconds=2.0,
    )
    assert not result["stopped"] and result["servo_steps"] == 30
    z = result["trace"]["tcp"][:, 2]
    assert np.all(np.diff(z) < 0)
    assert z[0] - z[-1] == pytest.approx(K_P * 0.002 * 2.0, rel=0.05)


def test_trials_are_a_pure_function_of_seed_and_index():
    a, b = evaluation_trials(3, 50), evaluation_trials(3, 50)
    assert [t.n_mushrooms for t in a] == [2, 3, 4, 5] * 12 + [2, 3]
    assert all(x.rng.random() == y.rng.random() for x, y in zip(a, b))
    assert evaluation_trials(3, 8)[7].rng.random() == evaluation_trials(3, 50)[7].rng.random()
    assert evaluation_trials(4, 1)[0].rng.random() != evaluation_trials(3, 1)[0].rng.random()


def test_failure_causes():
    assert classify_failure(True, 0.05, 0.05) is None
    assert classify_failure(False, 0.002, 0.006) == "z"
    assert classify_failure(False, 0.015, 0.001) == "xy"
    assert classify_failure(False, 0.002, -0.001) == "other"


def test_the_cut_backs_over_the_still_grasp_to_the_first_yaw_change():
    actions = np.zeros((8, 5), np.float32)
    actions[:3, 2] = -0.01  # servo
    actions[3:, 4] = 1.0  # grasp from step 3
    actions[5:7, 3] = 1.0  # twist at steps 5, 6
    yaw = np.array([0, 0, 0, 0, 0, 0, 0.07, 0.14, 0.14])
    assert cut_index(actions, yaw) == (3, 5)
    segment = manipulation_segment({"actions": actions, "yaw": yaw, "control_hz": 15})
    np.testing.assert_array_equal(segment.actions, actions[3:])


def test_the_oracle_picks_a_few_trials(env, segment):
    summary = run_trials(OraclePredictor(env), segment, base_seed=11, count=4, env=env)
    assert summary["trials"] == 4 and summary["stopped"] == 4
    assert summary["success_rate"] >= 0.75
    for result in summary["results"]:
        assert result["xy_error"] < DELTA and abs(result["z_error"]) < DELTA


def test_a_biased_predictor_stops_off_target_and_fails_in_z(env, segment):
    """A decoder that reads the target 8 mm lower than it is stops 8 mm too high: a z failure."""
    trial = evaluation_trials(11, 2)[1]
    biased = OraclePredictor(env, bias=(0.0, 0.0, 0.008))
    result = servo_rollout(biased, env, trial.rng, segment=segment, n_mushrooms=trial.n_mushrooms)
    assert result["stopped"] and result["z_error"] == pytest.approx(0.008, abs=0.0015)
    assert not result["success"] and result["cause"] == "z"
