"""Chapter 6's visual servoing: the controller of Eq. 6.4, the rollout loop and the trials.

Controller (Eq. 6.4).  The target position decoder predicts g(h_t), the grasp point
relative to the gripper in the gripper's cartesian frame.  The gripper moves with

    v_{t+1} = K_p g(h_t)   while |m_t - g(h_t)| >= delta,   v_{t+1} = 0   otherwise,

where m_t is "the current position of the gripper" expressed in the frame of g, i.e.
the origin of the gripper frame, m_t = 0: servoing ends when "the distance between the
current position of the gripper and the target position estimate is less than a
threshold" (§6.1), with delta = 1 mm (§6.4).  |.| is the Euclidean norm.  The gantry's
motors saturate; a velocity beyond `max_speed` on any axis is scaled down as a whole,
so the direction of Eq. 6.4 is kept.  The yaw is not servoed.

Rollout.  The predictor sees the last `history` (5, the LSTM's sequence length) images
and z readings, oldest first; before five frames exist the first one is repeated.  Once
the rule says stop, the expert's manipulation segment is replayed (`ch6_replay`), and the
trial succeeds if the target is still held after the lift.  If the rule never fires
within `max_servo_seconds`, the manipulation is replayed from wherever the gripper is
(`stopped` is then False), so every trial ends with a grasp attempt.

Failure causes.  The thesis attributes most failures to z errors.  A failed trial's
cause ("xy", "z" or "other") is read from the true grasp-point error when servoing ended
(`reap.ch6.causes`).  The label a rollout returns is provisional, against fixed
thresholds; Table 6.2 and the findings re-read it against the grasp envelope measured in
the same run (`reap.ch6.envelope`).

Trials.  Trial i of an evaluation is a cluster of 2 + (i mod 4) mushrooms drawn from
`episode_rng(base_seed, i)`: a pure function of (base seed, index), the same for every
approach, with the four cluster sizes in turn.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from reap.ch6.causes import classify_failure, count_causes
from reap.ch6.replay import ManipulationSegment, replay
from reap.core.seeding import episode_rng

DELTA = 0.001  # m (§6.4)
K_P = 1.5  # 1/s: ~10 % of the error per 15 Hz step, no overshoot with one step of delay
HISTORY = 5  # frames seen by the LSTM decoder (Table 6.1)
MAX_SERVO_SECONDS = 30.0
CLUSTER_SIZES = (2, 3, 4, 5)

Predictor = Callable[[np.ndarray, np.ndarray], np.ndarray]


def servo_velocity(
    prediction, k_p: float = K_P, delta: float = DELTA, max_speed: float | None = None
) -> tuple[np.ndarray, bool]:
    """Eq. 6.4 for one prediction g (gripper frame): (velocity in the gripper frame, stop).

    m_t, the gripper's own position in the frame of g, is the origin.
    """
    g = np.asarray(prediction, np.float64).reshape(3)
    m = np.zeros(3)
    if np.linalg.norm(m - g) < delta:
        return np.zeros(3), True
    velocity = k_p * g
    if max_speed is not None:
        peak = float(np.max(np.abs(velocity)))
        if peak > max_speed:
            velocity *= max_speed / peak
    return velocity, False


def yaw_rotation(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def servo_action(
    prediction, yaw: float, k_p: float = K_P, delta: float = DELTA, max_speed: float | None = None
) -> tuple[np.ndarray, bool]:
    """The env's 5-D action for Eq. 6.4 (world-frame velocity, no twist, valve closed), and stop."""
    velocity, stop = servo_velocity(prediction, k_p, delta, max_speed)
    action = np.zeros(5, np.float32)
    action[:3] = yaw_rotation(yaw) @ velocity
    return action, stop


class ObservationHistory:
    """The last n images and z readings, oldest first, padded with the first at the start."""

    def __init__(self, length: int = HISTORY):
        self.length = int(length)
        self.images: deque = deque(maxlen=self.length)
        self.z: deque = deque(maxlen=self.length)

    def push(self, obs: dict) -> None:
        image, z = obs["rgb"], float(np.asarray(obs["z"]).reshape(-1)[0])
        if not self.images:
            for _ in range(self.length):
                self.images.append(image)
                self.z.append(z)
        else:
            self.images.append(image)
            self.z.append(z)

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        return np.stack(self.images), np.asarray(self.z, np.float32)


@dataclass
class Ch6Trial:
    index: int
    n_mushrooms: int
    rng: np.random.Generator


def trial_cluster_size(index: int) -> int:
    return CLUSTER_SIZES[int(index) % len(CLUSTER_SIZES)]


def evaluation_trials(base_seed: int, count: int = 50) -> list[Ch6Trial]:
    """The shared evaluation trials (see the module docstring)."""
    return [Ch6Trial(i, trial_cluster_size(i), episode_rng(base_seed, i)) for i in range(int(count))]


class OraclePredictor:
    """The true grasp point relative to the gripper, optionally biased and noisy (tests, baselines)."""

    def __init__(self, env, noise_std: float = 0.0, bias=(0.0, 0.0, 0.0), rng: np.random.Generator | None = None):
        self.env = env
        self.noise_std = float(noise_std)
        self.bias = np.asarray(bias, np.float64).reshape(3)
        self.rng = rng or np.random.default_rng(0)

    def __call__(self, images: np.ndarray, z: np.ndarray) -> np.ndarray:
        rel = self.env.target_rel() + self.bias
        if self.noise_std:
            rel = rel + self.rng.normal(0.0, self.noise_std, size=3)
        return rel


def servo_rollout(
    predict_fn: Predictor,
    env,
    trial_rng: np.random.Generator,
    *,
    segment: ManipulationSegment,
    n_mushrooms: int | None = None,
    k_p: float = K_P,
    delta: float = DELTA,
    history: int = HISTORY,
    max_servo_seconds: float = MAX_SERVO_SECONDS,
    reset_options: dict | None = None,
    keep_images: bool = False,
) -> dict:
    """One trial: servo with `predict_fn(images, z) -> (3,)` until Eq. 6.4 stops, then replay `segment`.

    Returns success, stopped, servo_steps, servo_seconds, xy_error and z_error (m, true,
    when servoing ended; z_error > 0 means the gripper is too high), cause (provisional,
    see the module docstring), the per-step inference time, the replay's outcome and the
    trace (t, tcp, yaw, prediction, true relative position).  `keep_images` adds the
    images the predictor saw.
    """
    options = {"rng": trial_rng, **(reset_options or {})}
    if n_mushrooms is not None:
        options["n_mushrooms"] = int(n_mushrooms)
    obs, info = env.reset(options=options)
    if hasattr(predict_fn, "reset"):
        predict_fn.reset()
    frames = ObservationHistory(history)
    frames.push(obs)
    max_speed = env.config.max_speed
    max_steps = int(round(max_servo_seconds * env.config.control_hz))
    state = info["state"]
    rows, predictions, truths, images, act_seconds = [], [], [], [], []
    stopped = False
    for _ in range(max_steps + 1):
        image_hist, z_hist = frames.arrays()
        started = time.perf_counter()
        prediction = np.asarray(predict_fn(image_hist, z_hist), np.float64).reshape(3)
        act_seconds.append(time.perf_counter() - started)
        if not np.all(np.isfinite(prediction)):
            raise ValueError(f"the predictor returned {prediction} at step {len(rows)}")
        rows.append((state["time"], *state["tcp"], state["yaw"]))
        predictions.append(prediction)
        truths.append(state["target_rel"])
        if keep_images:
            images.append(obs["rgb"])
        action, stopped = servo_action(prediction, state["yaw"], k_p, delta, max_speed)
        if stopped or len(rows) > max_steps:
            break
        obs, _, _, _, info = env.step(action)
        state = info["state"]
        frames.push(obs)
    rel = np.asarray(state["target_rel"])
    xy_error, z_error = float(np.hypot(rel[0], rel[1])), float(-rel[2])
    servo_steps = len(rows) - 1
    outcome = replay(env, segment)
    table = np.asarray(rows, np.float64)
    trace = {
        "t": table[:, 0],
        "tcp": table[:, 1:4],
        "yaw": table[:, 4],
        "prediction": np.asarray(predictions),
        "target_rel": np.asarray(truths),
        "replay": outcome.pop("trace"),
    }
    if keep_images:
        trace["rgb"] = np.asarray(images)
    return {
        "success": outcome["success"],
        "stopped": bool(stopped),
        "servo_steps": servo_steps,
        "servo_seconds": servo_steps / env.config.control_hz,
        "xy_error": xy_error,
        "z_error": z_error,
        "cause": classify_failure(outcome["success"], xy_error, z_error),
        "outrooted": outcome["outrooted"],
        "n_mushrooms": env.layout.n_mushrooms,
        "act_seconds": np.asarray(act_seconds),
        "trace": trace,
    }


def run_trials(
    predict_fn: Predictor,
    segment: ManipulationSegment,
    base_seed: int,
    count: int = 50,
    *,
    env=None,
    indices: Sequence[int] | None = None,
    **rollout_kwargs,
) -> dict:
    """Roll the shared trials (all `count`, or `indices` of them); per-trial results and a summary."""
    from reap.ch6.env import GantryPickEnv

    owned = env is None
    env = env or GantryPickEnv()
    trials = evaluation_trials(base_seed, count)
    if indices is not None:
        trials = [trials[i] for i in indices]
    results = []
    try:
        for trial in trials:
            result = servo_rollout(
                predict_fn, env, trial.rng, segment=segment, n_mushrooms=trial.n_mushrooms, **rollout_kwargs
            )
            result["index"] = trial.index
            results.append(result)
    finally:
        if owned:
            env.close()
    return {
        "results": results,
        "successes": sum(r["success"] for r in results),
        "trials": len(results),
        "success_rate": sum(r["success"] for r in results) / max(1, len(results)),
        "causes": count_causes(results),
        "stopped": sum(r["stopped"] for r in results),
    }
