"""Chapter-5 rollouts: the shared evaluation trials, one policy trial, the expert's trace.

Trials.  The thesis evaluates every model on 50 trials, 10 per mock-up, the held-out
mock-up 5 included (§5.4).  Trial i uses mock-up 1 + (i mod 5) and the generator
`episode_rng(base_seed, i)`, so a trial is a pure function of (base seed, index): every
model and seed meets the same 50 start positions, mock-up yaws and lights.

Policies are rolled out at the thesis's 3 Hz control rate and get the observation dict
(`rgb`, `ee_pos`, `ee_yaw`, `grip`); the env thresholds the close trigger at 0.5.  A
policy with memory (frame history, action chunks) exposes `reset()`, which is called
before each trial.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from reap.core.rollout import run_episode
from reap.core.seeding import episode_rng as make_episode_rng
from reap.sims.xarm.expert import PickExpert
from reap.sims.xarm.mockups import MOCKUPS
from reap.sims.xarm.pick import XArmPickConfig, XArmPickEnv

EVAL_CONTROL_HZ = 3.0
EXPERT_RECORD_HZ = 30.0
TRACE_STATE_KEYS = ("time", "ee_pos", "ee_yaw", "closed")

Policy = Callable[[dict], np.ndarray]


@dataclass
class Trial:
    index: int
    mockup_id: int
    rng: np.random.Generator


def trial_mockup(index: int) -> int:
    """Mock-up of trial `index`: the five in turn, so any 5 n trials hold n of each."""
    ids = sorted(MOCKUPS)
    return ids[int(index) % len(ids)]


def evaluation_trials(base_seed: int, count: int = 50, first: int = 0) -> list[Trial]:
    """The shared evaluation trials ``first`` .. ``first + count - 1`` (a round of them,
    reap.core.rounds): trial i is (mock-up 1 + i mod 5, episode_rng(base_seed, i))."""
    return [
        Trial(i, trial_mockup(i), make_episode_rng(base_seed, i)) for i in range(int(first), int(first) + int(count))
    ]


def _trace(episode: dict) -> dict:
    """x, y, z, yaw (unwrapped) and the close state over time, final state included (Fig 5.7)."""
    obs, final = episode["obs"], episode["final_state"]
    t = np.append(obs["time"], final["time"])
    pos = np.vstack([obs["ee_pos"].reshape(-1, 3), np.asarray(final["ee_pos"], np.float32)[None]])
    yaw = np.unwrap(np.append(obs["ee_yaw"], final["ee_yaw"]))
    close = np.append(obs["closed"], float(final["closed"]))
    return {"t": t, "x": pos[:, 0], "y": pos[:, 1], "z": pos[:, 2], "yaw": yaw, "close": close}


def _outcome(env: XArmPickEnv) -> dict:
    return {"bond_broken": not env.rooted, "mockup_id": env.layout.mockup_id, "seconds": env.elapsed}


def _env_for(
    env: XArmPickEnv | None, config: XArmPickConfig | None, max_seconds: float, render_images: bool
) -> tuple[XArmPickEnv, bool]:
    if env is not None:
        if abs(env.config.max_seconds - max_seconds) > 1e-9:
            raise ValueError(f"env stops at {env.config.max_seconds} s, max_seconds asks for {max_seconds} s")
        return env, False
    config = dataclasses.replace(config or XArmPickConfig(), max_seconds=float(max_seconds))
    return XArmPickEnv(config, render_images=render_images), True


def rollout_ch5(
    policy_fn: Policy,
    mockup_id: int,
    episode_rng: np.random.Generator,
    max_seconds: float = 30.0,
    *,
    env: XArmPickEnv | None = None,
    config: XArmPickConfig | None = None,
    control_hz: float = EVAL_CONTROL_HZ,
) -> dict:
    """One trial of `policy_fn` (obs dict -> 5-D action) at `control_hz`.

    Returns success, steps, seconds, the per-step inference time and the trace
    (t, x, y, z, yaw, close) for Fig 5.7.  Pass a fresh generator per trial
    (`evaluation_trials` or `reap.core.seeding.episode_rng`): generators are consumed.
    An `env` may be passed to reuse one pybullet client over many trials.
    """
    env, owned = _env_for(env, config, max_seconds, render_images=True)
    if hasattr(policy_fn, "reset"):
        policy_fn.reset()
    try:
        episode = run_episode(
            env,
            lambda obs, _state: policy_fn(obs),
            episode_rng,
            record_images=False,
            reset_options={"mockup_id": int(mockup_id), "control_hz": float(control_hz)},
            obs_keys=(),
            state_keys=TRACE_STATE_KEYS,
            outcome=_outcome,
        )
    finally:
        if owned:
            env.close()
    return {
        "success": episode["success"],
        "steps": episode["steps"],
        "seconds": episode["seconds"],
        "mockup_id": int(mockup_id),
        "bond_broken": episode["bond_broken"],
        "act_seconds": episode["act_seconds"],
        "trace": _trace(episode),
    }


def expert_trace_ch5(
    mockup_id: int,
    episode_rng: np.random.Generator,
    max_seconds: float = 30.0,
    *,
    config: XArmPickConfig | None = None,
    record_hz: float = EXPERT_RECORD_HZ,
) -> dict:
    """The rule-based expert on a trial's layout (same generator, same start): Fig 5.7's reference.

    The expert runs at the recording rate (30 Hz); it needs no images, so none are drawn.
    """
    env, _ = _env_for(None, config, max_seconds, render_images=False)
    expert = PickExpert()
    try:
        episode = run_episode(
            env,
            lambda _obs, state: expert.act(state),
            episode_rng,
            record_images=False,
            reset_options={"mockup_id": int(mockup_id), "control_hz": float(record_hz)},
            obs_keys=(),
            state_keys=TRACE_STATE_KEYS,
            outcome=_outcome,
        )
    finally:
        env.close()
    return {
        "success": episode["success"],
        "steps": episode["steps"],
        "seconds": episode["seconds"],
        "mockup_id": int(mockup_id),
        "bond_broken": episode["bond_broken"],
        "trace": _trace(episode),
    }
