"""Recording the xArm scene at the camera's rate and sub-sampling to the 3 Hz control rate.

The thesis recorded video and proprioception at "~30 Hz" and, to run every model at the
same 3 Hz control rate, split each 17-20 s demonstration into 10-13 sub-sampled
trajectories (§5.4).  Each demonstration is recorded at a rate from ``RECORD_HZ_CHOICES``
(30, 33, 36, 39 Hz: k = rate / 3 = 10..13), so that a sub-sampled step is exactly 1/3 s
(see ``reap.sims.xarm.pick.hold_physics_steps``).  Chapters 5 and 7b record this way.

Sub-sampling.  Trajectory o (o = 0..k-1) takes recorded frames o, o+k, o+2k, ...; its
step j pairs frame o+jk with the action that, held for 1/3 s, moves the gripper as the
k recorded actions o+jk .. o+jk+k-1 did: their mean, weighted by how long each was held
(the env integrates the commanded pose at every physics step, so the replayed pose at
every 1/3 s boundary is exactly the recorded one).  The close trigger becomes the
fraction of that 1/3 s the gripper was closed, which the env's 0.5 threshold turns back
into "closed for most of the interval".  A final window shorter than k frames is
dropped, so trajectory o has floor((N - o) / k) steps and every frame is used once.
"""

from __future__ import annotations

import numpy as np

from reap.sims.xarm.pick import ACTION_DIM, hold_physics_steps

RECORD_HZ_CHOICES = (30, 33, 36, 39)
CONTROL_HZ = 3
OBS_KEYS = ("rgb", "ee_pos", "ee_yaw", "grip")
RECORDED_STATE_KEYS = ("time", "closed", "grip_force", "cap_centre", "target_pos", "target_yaw")


def subsample_stride(record_hz: float, control_hz: float = CONTROL_HZ) -> int:
    """k = record_hz / control_hz, which must be a whole number."""
    stride = record_hz / control_hz
    if abs(stride - round(stride)) > 1e-9 or round(stride) < 1:
        raise ValueError(f"record rate {record_hz} Hz is not a whole multiple of {control_hz} Hz")
    return int(round(stride))


def subsample_actions(actions: np.ndarray, durations: np.ndarray, close_threshold: float = 0.5) -> np.ndarray:
    """The one action that, held for the summed duration, does what `actions` did in turn.

    Velocities: the duration-weighted mean.  Close trigger: the fraction of the time the
    gripper was closed (each recorded trigger thresholded as the env does).
    """
    weights = np.asarray(durations, np.float64) / float(np.sum(durations))
    out = np.empty(ACTION_DIM, np.float32)
    out[:4] = weights @ np.asarray(actions, np.float64)[:, :4]
    out[4] = weights @ (np.asarray(actions)[:, 4] > close_threshold).astype(np.float64)
    return out


def subsample_offsets(stride: int, count: int | None) -> list[int]:
    """`count` offsets spread evenly over 0..stride-1 (all of them for None or count >= stride).

    The k trajectories of one demonstration are near-duplicates (the same scenes 1/30 s
    apart), so a small profile keeps a few of them and records more demonstrations instead.
    """
    if count is None or int(count) >= stride:
        return list(range(stride))
    if int(count) < 1:
        raise ValueError(f"offsets per demonstration must be >= 1, got {count}")
    return sorted({int(v) for v in np.linspace(0, stride - 1, int(count)).round()})


def subsample(
    episode: dict,
    control_hz: float = CONTROL_HZ,
    offsets_per_demo: int | None = None,
    obs_keys: tuple[str, ...] = OBS_KEYS,
) -> list[dict]:
    """Split one recorded episode into its sub-sampled trajectories (offsets 0..k-1, or a spread subset).

    Each trajectory keeps the recorded ``obs_keys`` at its frames (chapter 7b adds its target pixels)."""
    k = subsample_stride(episode["record_hz"], control_hz)
    n = len(episode["actions"])
    durations = np.array([hold_physics_steps(i, episode["sim_hz"], episode["record_hz"]) for i in range(n)])
    trajectories = []
    for offset in subsample_offsets(k, offsets_per_demo):
        steps = (n - offset) // k
        if steps == 0:
            continue
        frames = offset + k * np.arange(steps)
        actions = np.stack(
            [
                subsample_actions(
                    episode["actions"][f : f + k], durations[f : f + k], episode.get("close_threshold", 0.5)
                )
                for f in frames
            ]
        )
        obs = {key: episode["obs"][key][frames] for key in obs_keys if key in episode["obs"]}
        obs["mockup_id"] = np.full(steps, episode["mockup_id"], np.int32)
        rewards = np.zeros(steps, np.float32)
        rewards[-1] = float(episode["success"])
        dones = np.zeros(steps, np.uint8)
        dones[-1] = 1
        trajectories.append(
            {
                "obs": obs,
                "actions": actions,
                "rewards": rewards,
                "dones": dones,
                "success": episode["success"],
                "episode_seed": episode.get("episode_seed", []),
                "attrs": {
                    "mockup_id": int(episode["mockup_id"]),
                    "offset": int(offset),
                    "stride": int(k),
                    "record_hz": float(episode["record_hz"]),
                    "control_hz": float(control_hz),
                    "source_episode": int(episode.get("source_episode", 0)),
                    "recorded_seconds": float(episode["seconds"]),
                },
            }
        )
    return trajectories
