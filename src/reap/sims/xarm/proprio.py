"""Proprioceptive input of the xArm policies (chapters 5 and 7b): what the robot reports besides the image.

The thesis feeds its policies "ultra simple visual and proprioceptive input" (chapter 5;
chapter 7: "the image frame from the eye-in-hand camera and the z and yaw
measurements"; Fig 5.1 concatenates them with the image embedding).  The image alone
leaves about half of every demonstration ambiguous: once the pads close, the cap sits
fixed between them and closing, twisting and lifting look alike to the camera.  The
gripper's height, yaw and opening tell those phases apart.

x and y are left out on purpose: the mock-up stands at one place in the workspace, so
they would let a policy find the cap without looking at the image.

Features, in this order (``PROPRIO_FEATURES`` per key):
    z     TCP height above the table (m)
    yaw   sin(yaw), cos(yaw)            (continuous across the +-pi wrap)
    grip  pad opening (1 open, 0 shut)
The policy normalises them with the training data's mean and std (kept in the checkpoint).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

PROPRIO_FEATURES = {"z": 1, "yaw": 2, "grip": 1}
DEFAULT_PROPRIO = ["z", "yaw", "grip"]


def check_proprio_keys(keys: Sequence[str]) -> list[str]:
    keys = [str(k) for k in keys]
    unknown = [k for k in keys if k not in PROPRIO_FEATURES]
    if unknown:
        raise ValueError(f"unknown proprioceptive inputs {unknown}; choose from {list(PROPRIO_FEATURES)}")
    if len(set(keys)) != len(keys):
        raise ValueError(f"proprioceptive inputs repeat: {keys}")
    return keys


def proprio_dim(keys: Sequence[str]) -> int:
    return sum(PROPRIO_FEATURES[k] for k in check_proprio_keys(keys))


def proprio_features(ee_pos, ee_yaw, grip, keys: Sequence[str]) -> np.ndarray:
    """(..., P) float32 features from TCP positions (..., 3), yaws (..., [1]) and openings (..., [1])."""
    pos = np.asarray(ee_pos, np.float64)
    lead = pos.shape[:-1]
    yaw = np.asarray(ee_yaw, np.float64).reshape(lead)
    opening = np.asarray(grip, np.float64).reshape(lead)
    parts = {"z": [pos[..., 2]], "yaw": [np.sin(yaw), np.cos(yaw)], "grip": [opening]}
    cols = [c for k in check_proprio_keys(keys) for c in parts[k]]
    if not cols:
        return np.zeros((*lead, 0), np.float32)
    return np.stack(cols, axis=-1).astype(np.float32)


def observation_proprio(obs: dict, keys: Sequence[str]) -> np.ndarray:
    """(P,) features of one env observation (XArmPickEnv's ``ee_pos``, ``ee_yaw``, ``grip``)."""
    return proprio_features(obs["ee_pos"], obs["ee_yaw"], obs["grip"], keys)
