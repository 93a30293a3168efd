"""Chapter-5 demonstrations: recorded at ~30 Hz, sub-sampled to the 3 Hz control rate.

The thesis recorded video and proprioception at "~30 Hz" and, to run every model at
the same 3 Hz control rate, split each 17-20 s demonstration into 10-13 sub-sampled
trajectories (§5.4); the 400 demonstrations gave ~244,000 steps.  Both numbers say
the real recording rate was not exactly 30 Hz: 10-13 trajectories at 3 Hz need 30-39 Hz,
and 244,000 / 400 / ~18.5 s is ~33 Hz.  Here each demonstration is recorded at a rate
drawn from `RECORD_HZ_CHOICES` (30, 33, 36, 39 Hz: k = rate / 3 = 10..13), so that a
sub-sampled step is exactly 1/3 s.  Recording and sub-sampling are the xArm scene's
(``reap.sims.xarm.recording``, which chapter 7b uses too).

Shard layout (robomimic, one `demo_*` per sub-sampled trajectory):

    obs/rgb (T, 56, 84, 3) uint8    obs/ee_pos (T, 3)   obs/ee_yaw (T, 1)   obs/grip (T, 1)
    obs/mockup_id (T,) int32        actions (T, 5)      rewards (T,)        dones (T,)
    demo attrs: mockup_id, source_episode, offset, stride, record_hz, control_hz, episode_seed
    data attrs: control_hz, sim_hz, recorded_episodes, mockups (JSON), kind = "expert"

Trajectories of one recorded episode share `source_episode` (and `episode_seed`):
split training and validation data by it, never by trajectory.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import time
from collections.abc import Iterable, Sequence

import numpy as np
from tqdm import tqdm

from reap.core.hdf5 import check_shard, read_episodes, write_shard
from reap.core.rollout import run_episode
from reap.core.seeding import episode_rng, seed_everything
from reap.sims.xarm.expert import PickExpert
from reap.sims.xarm.mockups import HELD_OUT_MOCKUP, MOCKUPS
from reap.sims.xarm.pick import ACTION_DIM, XArmPickConfig, XArmPickEnv
from reap.sims.xarm.recording import (
    CONTROL_HZ,
    OBS_KEYS,
    RECORD_HZ_CHOICES,
    RECORDED_STATE_KEYS,
    subsample,
    subsample_stride,
)

log = logging.getLogger(__name__)

SHARD_OBS_KEYS = OBS_KEYS + ("mockup_id",)


def record_demonstration(
    env: XArmPickEnv,
    mockup_id: int,
    rng: np.random.Generator,
    record_hz: float,
    expert: PickExpert | None = None,
    render: bool = True,
) -> dict:
    """One expert episode at `record_hz`: run_episode's record plus the rate it was taken at."""
    expert = expert or PickExpert()
    expert.reset()
    episode = run_episode(
        env,
        lambda _obs, state: expert.act(state),
        rng,
        record_images=render,
        reset_options={"mockup_id": int(mockup_id), "control_hz": float(record_hz)},
        obs_keys=OBS_KEYS,
        state_keys=RECORDED_STATE_KEYS,
        outcome=lambda e: {"bond_broken": not e.rooted, "seconds": e.elapsed},
    )
    episode.update(
        mockup_id=int(mockup_id),
        record_hz=float(record_hz),
        sim_hz=int(env.config.sim_hz),
        close_threshold=float(env.config.close_threshold),
    )
    return episode


def _check_mockups(mockups: Sequence[int], allow_held_out: bool) -> list[int]:
    mockups = [int(m) for m in mockups]
    if not mockups:
        raise ValueError("no mock-ups given")
    unknown = sorted(set(mockups) - set(MOCKUPS))
    if unknown:
        raise ValueError(f"unknown mock-ups {unknown}; have {sorted(MOCKUPS)}")
    if HELD_OUT_MOCKUP in mockups and not allow_held_out:
        raise ValueError(f"mock-up {HELD_OUT_MOCKUP} is held out for evaluation and never in training data")
    return mockups


def generate_ch5_shard(
    mockups: Sequence[int],
    episodes: int,
    seed: int,
    out: str,
    *,
    record_hz_choices: Sequence[int] = RECORD_HZ_CHOICES,
    control_hz: float = CONTROL_HZ,
    config: XArmPickConfig | None = None,
    render: bool = True,
    allow_held_out: bool = False,
    keep_failures: bool = False,
    offsets_per_demo: int | None = None,
) -> dict:
    """Record `episodes` expert demonstrations, sub-sample them and write one HDF5 shard.

    Episode i uses mock-up mockups[i mod len(mockups)] and the generator
    episode_rng(seed, i), split into two streams: the layout (start, mock-up yaw, light)
    and the recording rate.  The shard is a pure function of its arguments; shards get
    distinct seeds from the workflow.  Failed demonstrations (rare) are left out unless
    `keep_failures`; the summary counts them.  `offsets_per_demo` keeps that many of each
    demonstration's k sub-sampled trajectories (evenly spread offsets; None keeps all k).
    """
    mockups = _check_mockups(mockups, allow_held_out)
    for rate in record_hz_choices:
        subsample_stride(rate, control_hz)
    seed_everything(seed)
    config = config or XArmPickConfig()
    env = XArmPickEnv(config, render_images=render)
    summary = {
        "mockups": mockups,
        "episodes": int(episodes),
        "seed": int(seed),
        "successes": 0,
        "failed": 0,
        "trajectories": 0,
        "samples": 0,
        "recorded_seconds": [],
        "record_hz": [],
        "wall_seconds": 0.0,
    }
    expert = PickExpert()

    def trajectories() -> Iterable[dict]:
        for index in tqdm(range(int(episodes)), desc=f"ch5 demos seed {seed}", unit="demo"):
            layout_rng, rate_rng = episode_rng(seed, index).spawn(2)
            record_hz = int(record_hz_choices[int(rate_rng.integers(len(record_hz_choices)))])
            mockup_id = mockups[index % len(mockups)]
            started = time.perf_counter()
            episode = record_demonstration(env, mockup_id, layout_rng, record_hz, expert, render=render)
            summary["wall_seconds"] += time.perf_counter() - started
            episode.update(episode_seed=[int(seed), index], source_episode=index)
            summary["successes" if episode["success"] else "failed"] += 1
            if not episode["success"]:
                log.warning(
                    "demonstration %d (mock-up %d, seed %d) failed%s",
                    index,
                    mockup_id,
                    seed,
                    "" if keep_failures else "; left out",
                )
                if not keep_failures:
                    continue
            summary["recorded_seconds"].append(round(float(episode["seconds"]), 3))
            summary["record_hz"].append(record_hz)
            for trajectory in subsample(episode, control_hz, offsets_per_demo):
                summary["trajectories"] += 1
                summary["samples"] += len(trajectory["actions"])
                yield trajectory
        attrs["recorded_episodes"] = len(summary["record_hz"])  # write_shard reads attrs after the last episode

    env_args = {"env_name": "XArmPick", "type": "reap", "env_kwargs": dataclasses.asdict(config)}
    attrs = {
        "control_hz": float(control_hz),
        "sim_hz": int(config.sim_hz),
        "mockups": json.dumps(mockups),
        "record_hz_choices": json.dumps([int(r) for r in record_hz_choices]),
        "rendered": bool(render),
        "offsets_per_demo": -1 if offsets_per_demo is None else int(offsets_per_demo),
    }
    write_shard(out, trajectories(), env_args, "expert", attrs=attrs)
    env.close()
    log.info("wrote %s: %s", out, json.dumps({k: v for k, v in summary.items() if not isinstance(v, list)}))
    return summary


def check_ch5_shard(path: str) -> None:
    """Raise DatasetError naming `path` unless it is a complete chapter-5 shard."""
    check_shard(path, required_obs=SHARD_OBS_KEYS, action_dim=ACTION_DIM)


def read_ch5_shards(paths: Sequence[str], keys: tuple[str, ...] = SHARD_OBS_KEYS) -> list[dict]:
    """Every sub-sampled trajectory of the shards, in order, with its attributes."""
    trajectories = []
    for path in paths:
        trajectories.extend(read_episodes(path, keys=keys, required_obs=SHARD_OBS_KEYS, action_dim=ACTION_DIM))
    return trajectories
