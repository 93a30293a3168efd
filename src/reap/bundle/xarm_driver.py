"""The real xArm6 as a ``runner.Robot``, on the vendor's xarm-python-sdk (``pip install
'reap[robot]'``, or ``pip install xarm-python-sdk`` beside a bundle).  numpy only otherwise:
this file is copied into every bundle as ``xarm_driver.py``.

The policy's command (the manifest's ``action``) is five numbers: v_x, v_y in the gripper's
own frame (its yaw), v_z vertical, all m/s of the TCP; omega_yaw in rad/s; and a close
trigger.  The SDK's cartesian velocity mode (mode 5) takes [x, y, z] in mm/s in the base
frame and [rx, ry, rz] in rad/s with ``is_radian=True``.  So each command is

1. checked: a command that is not the manifest's action size or not finite (NaN, inf)
   stops the arm and raises ``RobotError`` (``np.clip`` would pass a NaN on); a finite one
   is clipped to the manifest's limits (``action.low`` / ``action.high``);
2. turned from the gripper frame into the base frame by the yaw last measured;
3. sent with ``vc_set_cartesian_velocity([1000 v_x, 1000 v_y, 1000 v_z, 0, 0, omega],
   is_radian=True, is_tool_coord=False, duration=...)``: roll and pitch stay at rest, as in
   the simulation, and ``duration`` (1.5 control periods) makes the controller stop the arm
   by itself when commands stop coming;
4. the gripper is closed (``set_gripper_position(closed)``) when the trigger crosses the
   manifest's ``close_threshold``, opened when it falls back, and left alone otherwise.

Any controller error, an SDK call that returns a non-zero code, or a command or reading
that is not finite stops the arm (zero velocity, then state 4) and raises ``RobotError``;
``stop()`` at the end of driving stops it too.

Readings: ``get_position(is_radian=True)`` gives the TCP in mm and its yaw; the policy's z
is above the table, so ``table_z_mm`` (the table's height in the base frame) is
subtracted, and ``yaw_offset_rad`` maps the tool's yaw to the policy's.  The gripper
opening is normalised between ``gripper_closed`` and ``gripper_open``.  The image comes from
``camera()``, an (H, W, 3) uint8 RGB frame at the manifest's resolution from the
eye-in-hand camera (mount and intrinsics in the manifest); the camera is the caller's.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

CARTESIAN_VELOCITY_MODE = 5
STOP_STATE = 4


class RobotError(RuntimeError):
    """The arm reported an error, or refused a command; it has been stopped."""


@dataclass(frozen=True)
class XArmSettings:
    table_z_mm: float = 0.0  # base-frame z of the table top (the policy's z is above it)
    yaw_offset_rad: float = 0.0  # tool yaw at which the gripper frame matches the policy's yaw 0
    gripper_open: float = 850.0  # xArm Gripper positions (0 .. 850)
    gripper_closed: float = 0.0
    command_periods: float = 1.5  # a velocity lasts this many control periods unless renewed


def gripper_to_base(v_x: float, v_y: float, yaw: float) -> tuple[float, float]:
    """A planar velocity in the gripper frame at ``yaw`` -> the base frame."""
    c, s = math.cos(yaw), math.sin(yaw)
    return c * v_x - s * v_y, s * v_x + c * v_y


class XArmDriver:
    """``arm`` is an ``xarm.wrapper.XArmAPI`` (or an object with its methods, for tests)."""

    def __init__(self, arm, camera: Callable[[], np.ndarray], manifest: Mapping, settings: XArmSettings | None = None):
        self.arm, self.camera, self.settings = arm, camera, settings or XArmSettings()
        action = manifest["action"]
        self.low, self.high = np.asarray(action["low"], np.float64), np.asarray(action["high"], np.float64)
        if self.low.shape != self.high.shape or not np.all(np.isfinite([*self.low, *self.high])):
            raise ValueError(f"the manifest's action limits {action['low']} .. {action['high']} are not finite bounds")
        self.close_threshold = float(action["close_threshold"])
        self.duration = self.settings.command_periods / float(manifest["control_hz"])
        self.done = False
        self._yaw: float | None = None
        self._closed: bool | None = None

    @classmethod
    def connect(cls, ip: str, camera, manifest: Mapping, settings: XArmSettings | None = None) -> XArmDriver:
        from xarm.wrapper import XArmAPI  # the optional extra

        driver = cls(XArmAPI(ip, is_radian=True), camera, manifest, settings)
        driver.start()
        return driver

    def _call(self, name: str, *args, **kwargs):
        result = getattr(self.arm, name)(*args, **kwargs)
        code = result[0] if isinstance(result, tuple) else result
        if code not in (0, None):
            self._halt()
            raise RobotError(f"xArm {name} returned code {code}; the arm is stopped")
        return result

    def _check(self) -> None:
        if getattr(self.arm, "error_code", 0):
            code = self.arm.error_code
            self._halt()
            raise RobotError(f"xArm controller error {code}; the arm is stopped")

    def _halt(self) -> None:
        self.arm.vc_set_cartesian_velocity([0.0] * 6, is_radian=True, is_tool_coord=False, duration=0)
        self.arm.set_state(STOP_STATE)

    def start(self) -> None:
        """Enable the arm in cartesian velocity mode and open the gripper."""
        self._call("clean_error")
        self._call("motion_enable", enable=True)
        self._call("set_mode", CARTESIAN_VELOCITY_MODE)
        self._call("set_state", 0)
        self._call("set_gripper_enable", True)
        self._call("set_gripper_mode", 0)
        self._set_gripper(False)

    def _set_gripper(self, closed: bool) -> None:
        if closed != self._closed:
            position = self.settings.gripper_closed if closed else self.settings.gripper_open
            self._call("set_gripper_position", position, wait=False)
            self._closed = closed

    def observe(self) -> dict:
        self._check()
        _, pose = self._call("get_position", is_radian=True)
        _, grip = self._call("get_gripper_position")
        s = self.settings
        self._yaw = float(pose[5]) - s.yaw_offset_rad
        opening = (float(grip) - s.gripper_closed) / (s.gripper_open - s.gripper_closed)
        return {
            "rgb": np.asarray(self.camera()),
            "ee_pos": np.array([pose[0] / 1000.0, pose[1] / 1000.0, (pose[2] - s.table_z_mm) / 1000.0], np.float32),
            "ee_yaw": np.array([self._yaw], np.float32),
            "grip": np.array([min(max(opening, 0.0), 1.0)], np.float32),
        }

    def _refuse(self, why: str) -> RobotError:
        self._halt()
        return RobotError(f"{why}; the arm is stopped")

    def send(self, command) -> None:
        if self._yaw is None:
            raise RobotError("send() before observe(): the gripper's yaw is not known")
        self._check()
        try:
            a = np.asarray(command, np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise self._refuse(f"command {command!r} is not numbers") from None
        if a.shape != self.low.shape or not np.all(np.isfinite(a)):
            raise self._refuse(f"command {a.tolist()} is not {len(self.low)} finite numbers")
        a = np.clip(a, self.low, self.high)
        v_x, v_y = gripper_to_base(a[0], a[1], self._yaw)
        speeds = [1000.0 * v_x, 1000.0 * v_y, 1000.0 * a[2], 0.0, 0.0, float(a[3])]
        if not all(math.isfinite(v) for v in speeds):  # a yaw reading that was not finite
            raise self._refuse(f"velocities {speeds} are not finite (yaw {self._yaw})")
        self._call("vc_set_cartesian_velocity", speeds, is_radian=True, is_tool_coord=False, duration=self.duration)
        self._set_gripper(bool(a[4] > self.close_threshold))

    def stop(self) -> None:
        self._halt()
