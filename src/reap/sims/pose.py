"""Pose helpers shared by the simulated scenes."""

from __future__ import annotations

import math

import numpy as np
import pybullet as pb


def quat_yaw(quat) -> float:
    """Yaw of a hand pointing down (rotation about world z)."""
    rot = np.asarray(pb.getMatrixFromQuaternion(quat)).reshape(3, 3)
    # The hand's x-axis lies in the horizontal plane when it points straight down.
    return math.atan2(rot[1, 0], rot[0, 0])
