"""Chapter 7b's demonstrations: the chapter-5 expert picking the target among its neighbours,
with the target pixel tracked on the rendered frames as it was recorded.

The thesis's expert "has access to the 3D location of the cap of the mushroom mock-up to
be picked"; the data also carry "the pixel coordinates of a point close to the target
mushroom in the image frame of the eye-in-hand camera", given at the start and tracked
with the Boosting tracker (§7.3).  Here the start pixel is the true projection of the
target's cap centre plus a small click error (``click_std`` pixels), the tracker then
runs on every recorded frame (at the recording rate, as a camera stream would feed it),
and each frame records the tracked pixel, the true one (for the drift figure) and whether
the track still holds.  Recording and sub-sampling to 3 Hz are chapter 5's (``reap.sims.xarm.recording``).

Shard layout: chapter 5's, plus

    obs/target_px (T, 2) float32        tracked pixel (u across, v down)
    obs/target_px_true (T, 2) float32   the target cap centre's projection
    obs/tracking (T,) uint8             1 while the tracker holds the target
    demo attrs: layout (JSON: the target and its neighbours)
"""

from __future__ import annotations

import dataclasses
import json
import logging
import time
from collections.abc import Iterable, Sequence

import numpy as np
from tqdm import tqdm

from reap.ch7b.goal import TargetTracker
from reap.ch7b.scene import GoalSceneConfig, goal_outcome, sample_goal_layout
from reap.core.hdf5 import check_shard, read_episodes, write_shard
from reap.core.rollout import run_episode
from reap.core.seeding import episode_rng, seed_everything
from reap.sims.xarm.expert import PickExpert
from reap.sims.xarm.pick import ACTION_DIM, IMAGE_HEIGHT, IMAGE_WIDTH, TrialLayout, XArmPickConfig, XArmPickEnv
from reap.sims.xarm.recording import (
    CONTROL_HZ,
    OBS_KEYS,
    RECORD_HZ_CHOICES,
    RECORDED_STATE_KEYS,
    subsample,
    subsample_stride,
)

log = logging.getLogger(__name__)

GOAL_KEYS = ("target_px", "target_px_true", "tracking")
SHARD_OBS_KEYS = OBS_KEYS + ("mockup_id",) + GOAL_KEYS


@dataclasses.dataclass(frozen=True)
class TrackerConfig:
    box_size: int = 14  # pixels: about a cap's width in the start frame
    min_similarity: float = 0.3
    click_std: float = 1.0  # pixels: how far from the cap's centre the start pixel is given


class GoalObserver:
    """The target pixel an episode's frames carry: clicked on the first, tracked after.

    ``observe(rgb, true_pixel)`` takes each frame in turn with the target's true pixel
    (used for the click and recorded beside the tracked one, never fed to the tracker).
    """

    def __init__(self, config: TrackerConfig, rng: np.random.Generator):
        self.config, self.rng = config, rng
        self.tracker: TargetTracker | None = None

    def observe(self, rgb: np.ndarray, true_pixel) -> dict:
        true_pixel = np.asarray(true_pixel, np.float32)
        if self.tracker is None:
            click = true_pixel + self.rng.normal(0.0, self.config.click_std, size=2)
            click = np.clip(click, 0.0, [IMAGE_WIDTH - 1e-3, IMAGE_HEIGHT - 1e-3])
            self.tracker = TargetTracker(rgb, click, self.config.box_size, self.config.min_similarity)
            pixel, tracking = self.tracker.pixel, True
        else:
            tracked = self.tracker.update(rgb)
            pixel, tracking = tracked.pixel, tracked.tracking
        return {
            "target_px": np.asarray(pixel, np.float32),
            "target_px_true": true_pixel,
            "tracking": np.uint8(tracking),
        }


def record_goal_demonstration(
    env: XArmPickEnv,
    layout: TrialLayout,
    record_hz: float,
    tracker: TrackerConfig,
    click_rng: np.random.Generator,
    expert: PickExpert | None = None,
) -> dict:
    """One expert episode in ``layout`` at ``record_hz``, its frames carrying the target pixel."""
    expert = expert or PickExpert()
    expert.reset()
    observer = GoalObserver(tracker, click_rng)
    goal: list[dict] = []

    def controller(obs: dict, state: dict) -> np.ndarray:
        goal.append(observer.observe(obs["rgb"], env.project(state["cap_centre"])))
        return expert.act(state)

    episode = run_episode(
        env,
        controller,
        np.random.default_rng(0),  # unused: the layout is given whole
        reset_options={"layout": layout, "control_hz": float(record_hz)},
        obs_keys=OBS_KEYS,
        state_keys=RECORDED_STATE_KEYS,
        outcome=lambda e: {"outcome": goal_outcome(e), "seconds": e.elapsed},
    )
    for key in GOAL_KEYS:
        episode["obs"][key] = np.stack([g[key] for g in goal])
    episode.update(
        mockup_id=int(layout.mockup_id),
        record_hz=float(record_hz),
        sim_hz=int(env.config.sim_hz),
        close_threshold=float(env.config.close_threshold),
    )
    return episode


def layout_json(layout: TrialLayout) -> str:
    return json.dumps(
        {
            "target": {"mockup_id": layout.mockup_id, "xy": list(layout.target_xy or ()), "yaw": layout.mockup_yaw},
            "neighbours": [dataclasses.asdict(n) for n in layout.neighbours],
        }
    )


def generate_ch7b_shard(
    episodes: int,
    seed: int,
    out: str,
    *,
    scene: GoalSceneConfig | None = None,
    tracker: TrackerConfig | None = None,
    record_hz_choices: Sequence[int] = RECORD_HZ_CHOICES,
    control_hz: float = CONTROL_HZ,
    config: XArmPickConfig | None = None,
    offsets_per_demo: int | None = None,
) -> dict:
    """Record ``episodes`` goal-conditioned demonstrations, sub-sample them, write one shard.

    Episode i draws its scene, its recording rate and its click from three streams of
    ``episode_rng(seed, i)``.  Demonstrations that do not pick the target (rare) are left
    out and counted.
    """
    for rate in record_hz_choices:
        subsample_stride(rate, control_hz)
    seed_everything(seed)
    config, scene, tracker = config or XArmPickConfig(), scene or GoalSceneConfig(), tracker or TrackerConfig()
    env = XArmPickEnv(config)
    expert = PickExpert()
    summary = {"episodes": int(episodes), "seed": int(seed), "successes": 0, "failed": 0, "trajectories": 0}
    summary.update(samples=0, tracking_lost=0, drift_px=[], wall_seconds=0.0)

    def trajectories() -> Iterable[dict]:
        for index in tqdm(range(int(episodes)), desc=f"ch7b demos seed {seed}", unit="demo"):
            layout_rng, rate_rng, click_rng = episode_rng(seed, index).spawn(3)
            layout = sample_goal_layout(config, scene, layout_rng)
            record_hz = int(record_hz_choices[int(rate_rng.integers(len(record_hz_choices)))])
            started = time.perf_counter()
            episode = record_goal_demonstration(env, layout, record_hz, tracker, click_rng, expert)
            summary["wall_seconds"] += time.perf_counter() - started
            if not episode["success"]:
                summary["failed"] += 1
                log.warning("demonstration %d (seed %d) ended %s; left out", index, seed, episode["outcome"])
                continue
            summary["successes"] += 1
            obs = episode["obs"]
            summary["tracking_lost"] += int(not obs["tracking"][-1])
            summary["drift_px"].append(float(np.linalg.norm(obs["target_px"] - obs["target_px_true"], axis=1).mean()))
            episode.update(episode_seed=[int(seed), index], source_episode=index)
            for trajectory in subsample(episode, control_hz, offsets_per_demo, obs_keys=OBS_KEYS + GOAL_KEYS):
                trajectory["attrs"]["layout"] = layout_json(layout)
                summary["trajectories"] += 1
                summary["samples"] += len(trajectory["actions"])
                yield trajectory

    env_args = {
        "env_name": "XArmGoalPick",
        "type": "reap",
        "env_kwargs": dataclasses.asdict(config),
        "scene": dataclasses.asdict(scene),
        "tracker": dataclasses.asdict(tracker),
    }
    attrs = {"control_hz": float(control_hz), "sim_hz": int(config.sim_hz), "rendered": True}
    write_shard(out, trajectories(), env_args, "expert", attrs=attrs)
    env.close()
    return summary


def check_ch7b_shard(path: str) -> None:
    """Raise DatasetError naming ``path`` unless it is a complete chapter-7b shard."""
    check_shard(path, required_obs=SHARD_OBS_KEYS, action_dim=ACTION_DIM)


def read_ch7b_shards(paths: Sequence[str], keys: tuple[str, ...] = SHARD_OBS_KEYS) -> list[dict]:
    """Every sub-sampled trajectory of the shards, in order, with its attributes."""
    out = []
    for path in paths:
        out.extend(read_episodes(path, keys=keys, required_obs=SHARD_OBS_KEYS, action_dim=ACTION_DIM))
    return out
