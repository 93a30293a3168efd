"""The xArm6 driver's mapping from bundle commands to xarm-python-sdk calls, against a
recording fake of the SDK's XArmAPI (the real arm is not here)."""

import math

import numpy as np
import pytest

from reap.bundle.runner import drive
from reap.bundle.xarm_driver import RobotError, XArmDriver, XArmSettings, gripper_to_base
from reap.sims.xarm.pick import gripper_to_world

MANIFEST = {
    "control_hz": 3.0,
    "action": {"low": [-0.05, -0.05, -0.05, -1.0, 0.0], "high": [0.05, 0.05, 0.05, 1.0, 1.0], "close_threshold": 0.5},
}


class RecordingArm:
    """XArmAPI's methods the driver uses: each call recorded, codes 0 unless told otherwise."""

    def __init__(self, pose=(300.0, 0.0, 150.0, math.pi, 0.0, 0.3), grip=850.0):
        self.calls, self.pose, self.grip, self.error_code, self.fail = [], list(pose), grip, 0, {}

    def __getattr__(self, name):
        if name.startswith("_"):
            raise AttributeError(name)

        def call(*args, **kwargs):
            self.calls.append((name, args, kwargs))
            code = self.fail.get(name, 0)
            if name == "get_position":
                return code, list(self.pose)
            if name == "get_gripper_position":
                return code, self.grip
            return code

        return call

    def named(self, name):
        return [(a, k) for n, a, k in self.calls if n == name]


def _driver(arm, **settings):
    frame = np.zeros((56, 84, 3), np.uint8)
    return XArmDriver(arm, lambda: frame, MANIFEST, XArmSettings(**settings))


def test_start_enables_cartesian_velocity_mode_and_opens_the_gripper():
    arm = RecordingArm()
    _driver(arm).start()
    assert [n for n, _, _ in arm.calls] == [
        "clean_error", "motion_enable", "set_mode", "set_state", "set_gripper_enable", "set_gripper_mode",
        "set_gripper_position",
    ]  # fmt: skip
    assert arm.named("set_mode") == [((5,), {})] and arm.named("set_gripper_position") == [((850.0,), {"wait": False})]


def test_readings_become_the_policys_observation():
    arm = RecordingArm(pose=(310.0, -20.0, 180.0, math.pi, 0.0, 0.5), grip=425.0)
    obs = _driver(arm, table_z_mm=30.0, yaw_offset_rad=0.2).observe()
    np.testing.assert_allclose(obs["ee_pos"], [0.31, -0.02, 0.15], atol=1e-6)
    np.testing.assert_allclose(obs["ee_yaw"], [0.3], atol=1e-6)
    np.testing.assert_allclose(obs["grip"], [0.5], atol=1e-6)
    assert obs["rgb"].shape == (56, 84, 3)


def test_a_command_is_clipped_turned_into_the_base_frame_and_sent_in_mm_per_s():
    arm = RecordingArm(pose=(300.0, 0.0, 150.0, math.pi, 0.0, 0.3))
    driver = _driver(arm)
    driver.observe()
    driver.send([0.02, 0.09, -0.01, 2.0, 0.0])  # v_y and omega beyond their limits
    ((args, kwargs),) = arm.named("vc_set_cartesian_velocity")
    expected = gripper_to_world([0.02, 0.05, -0.01], 0.3)  # the simulator's own rotation
    np.testing.assert_allclose(args[0][:3], 1000.0 * expected, atol=1e-9)
    assert args[0][3:] == [0.0, 0.0, 1.0]  # roll and pitch at rest, yaw rate clipped
    assert kwargs == {"is_radian": True, "is_tool_coord": False, "duration": pytest.approx(0.5)}
    np.testing.assert_allclose(gripper_to_base(1.0, 0.0, math.pi / 2), (0.0, 1.0), atol=1e-12)


def test_the_gripper_moves_only_when_the_trigger_crosses_the_threshold():
    arm = RecordingArm()
    driver = _driver(arm)
    driver.start()  # opens it
    driver.observe()
    for trigger in (0.2, 0.7, 0.9, 0.6, 0.3, 0.1):
        driver.send([0.0, 0.0, 0.0, 0.0, trigger])
    assert [a for a, _ in arm.named("set_gripper_position")] == [(850.0,), (0.0,), (850.0,)]


def test_a_controller_error_or_a_refused_call_stops_the_arm():
    arm = RecordingArm()
    driver = _driver(arm)
    driver.observe()
    arm.error_code = 22
    with pytest.raises(RobotError, match="controller error 22"):
        driver.send([0.01, 0.0, 0.0, 0.0, 0.0])
    assert arm.named("vc_set_cartesian_velocity")[-1][0][0] == [0.0] * 6 and arm.named("set_state")[-1][0] == (4,)
    arm = RecordingArm()
    arm.fail["vc_set_cartesian_velocity"] = 9
    driver = _driver(arm)
    driver.observe()
    with pytest.raises(RobotError, match="vc_set_cartesian_velocity returned code 9"):
        driver.send([0.01, 0.0, 0.0, 0.0, 0.0])
    assert arm.named("set_state")[-1][0] == (4,)
    with pytest.raises(RobotError, match="before observe"):
        _driver(RecordingArm()).send([0.0] * 5)


@pytest.mark.parametrize(
    "command", [[np.nan, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, np.inf, 0.0], [0.0, 0.0, 0.0, 0.0, np.nan], [0.0] * 4]
)
def test_a_command_that_is_not_finite_stops_the_arm_instead_of_moving_it(command):
    """``np.clip`` passes NaN on; the driver stops the arm (zero velocity, state 4) and raises."""
    arm = RecordingArm()
    driver = _driver(arm)
    driver.observe()
    with pytest.raises(RobotError, match="not 5 finite numbers; the arm is stopped"):
        driver.send(command)
    assert [a[0] for a, _ in arm.named("vc_set_cartesian_velocity")] == [[0.0] * 6]  # only the stop
    assert arm.named("set_state")[-1][0] == (4,) and arm.named("set_gripper_position") == []


def test_a_yaw_reading_that_is_not_finite_stops_the_arm():
    arm = RecordingArm(pose=(300.0, 0.0, 150.0, math.pi, 0.0, float("nan")))
    driver = _driver(arm)
    driver.observe()
    with pytest.raises(RobotError, match="not finite"):
        driver.send([0.01, 0.0, 0.0, 0.0, 0.0])
    assert [a[0] for a, _ in arm.named("vc_set_cartesian_velocity")] == [[0.0] * 6]


class _Runner:
    control_hz = 3.0

    def __init__(self):
        self.steps = 0

    def reset(self):
        self.steps = 0

    def step(self, observation):
        self.steps += 1
        return np.array([0.01, 0.0, 0.0, 0.0, 0.0], np.float32)


def test_driving_sends_one_command_per_step_and_stops_the_arm_at_the_end():
    arm = RecordingArm()
    steps = drive(_Runner(), _driver(arm), max_steps=4)
    velocities = [a[0] for a, _ in arm.named("vc_set_cartesian_velocity")]
    assert steps == 4 and len(velocities) == 5 and velocities[-1] == [0.0] * 6
    assert arm.named("set_state")[-1][0] == (4,)
