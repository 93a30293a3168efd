"""Rolling a chapter-7b pipeline out: shared scenes, the tracker online, picked / wrong / missed.

Trial i's scene, and the pixel the target is clicked at, come from
``episode_rng(episode_seed, i)`` (split into a scene and a click stream), the same for
every pipeline and seed, so outcomes pair trial by trial.  The rest of a trial's randomness
(Diffusion Policy's initial noise, RepL's tie-breaking noise, the tracker's ``rand()``)
restarts from the model's seed and the trial's index before it, so its outcome does not
depend on which trials ran before it in the same job: a round of trials
(reap.core.rounds) gives what one job would.  As on the robot, the camera
runs faster than the policy: the simulator steps at ``tracker_hz`` (30 Hz) holding each
3 Hz action for its whole 1/3 s (``reap.sims.xarm.pick`` integrates the commanded pose
at every physics step, so the motion is exactly the 3 Hz one), the tracker sees every
frame, and the policy sees every ``tracker_hz / control_hz``-th with the tracked pixel of
that moment.  A trial ends when a mock-up is picked (the target: success; another: "wrong
mushroom") or after ``max_seconds`` ("missed").

Trial 0's trace also holds, for a RepL pipeline, what Figs 7.10-7.11 draw: at every
policy step the frame, the tracked pixel, every cap's true pixel (the target first) and
the encoder's transport plan over the patches.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections import deque
from pathlib import Path

import numpy as np
import torch

from reap.ch7b.data import GoalObserver, TrackerConfig, layout_json
from reap.ch7b.goal import seed_tracker_noise
from reap.ch7b.models import Ch7bPolicy
from reap.ch7b.records import summarise
from reap.ch7b.scene import PICKED, GoalSceneConfig, goal_outcome, sample_goal_layout
from reap.ch7b.train import load_policy
from reap.core.device import evaluated_on
from reap.core.io import atomic_write, atomic_write_text
from reap.core.nn.heads import set_inference_steps
from reap.core.nn.repl import RePLModule
from reap.core.rounds import round_fields
from reap.core.seeding import derived_seed, episode_rng, make_generator, seed_everything
from reap.core.tracking import maybe_tracked_run
from reap.sims.xarm.pick import XArmPickConfig, XArmPickEnv
from reap.sims.xarm.proprio import observation_proprio

CONTROL_HZ = 3
# what the policy is given: the tracker's pixel (the thesis's setting) or, to measure the
# tracker's share in the misses, the target's true pixel
GOAL_PIXELS = ("tracked", "true")


_SAMPLING_TAG, _MESH_TAG, _TRACKER_TAG = 0x7B5A, 0x7B3E, 0x7B7C


def evaluation_scenes(config: XArmPickConfig, scene: GoalSceneConfig, episode_seed: int, trials: int, first: int = 0):
    """[(layout, click generator)] of the shared trials ``first`` .. ``first + trials - 1``."""
    out = []
    for i in range(int(first), int(first) + int(trials)):
        layout_rng, click_rng = episode_rng(episode_seed, i).spawn(2)
        out.append((sample_goal_layout(config, scene, layout_rng), click_rng))
    return out


class _History:
    """The policy's last frames, pixels and proprioception, the first repeated until there are enough."""

    def __init__(self, length: int):
        self.length = length
        self.items: deque = deque(maxlen=length)

    def push(self, rgb, pixel, proprio) -> None:
        if not self.items:
            self.items.extend([(rgb, pixel, proprio)] * self.length)
        else:
            self.items.append((rgb, pixel, proprio))

    def arrays(self):
        rgb, pixels, proprio = zip(*self.items, strict=True)
        return np.stack(rgb), np.stack(pixels), np.stack(proprio)


@torch.no_grad()
def slot_plan(policy: Ch7bPolicy, rgb: np.ndarray, pixel: np.ndarray) -> np.ndarray:
    """The RepL encoder's transport plan (patches, slots) on one frame with the goal put in.
    The tie-breaking noise's stream is restored afterwards, so taking the plan for a figure
    leaves the rollout as it would have been."""
    encoder = policy.encoder
    state = encoder.generator.get_state() if encoder.generator is not None else None
    plan = encoder.encode(policy.frames_tensor(rgb[None], np.asarray(pixel)[None]))[1][0]
    if state is not None:
        encoder.generator.set_state(state)
    return plan.numpy().astype(np.float32)


def cap_centres(state: dict) -> np.ndarray:
    """(mock-ups, 3) every cap's centre in the world, the target's first."""
    return np.asarray(state.get("caps", [state["cap_centre"]]), dtype=np.float64)


def cap_pixels(env: XArmPickEnv, state: dict) -> np.ndarray:
    """(mock-ups, 2) true image positions of every cap, the target's first."""
    return np.stack([env.project(c) for c in cap_centres(state)])


def grasp_geometry(tcp: np.ndarray, caps: np.ndarray, closing: np.ndarray) -> dict:
    """Where a trial's gripper went, from the TCP positions (T, 3), the caps (mock-ups, 3;
    the target first) and whether each step commanded the gripper closed (T,): the TCP's
    closest horizontal approach to the target, and at the first closing command the
    horizontal and vertical offset from the target's cap and which mock-up was nearest
    (0, the target).  It says whether a miss closed beside the target, on the way to
    another mushroom, or never closed."""
    xy = np.linalg.norm(tcp[:, None, :2] - caps[None, :, :2], axis=-1)  # (T, mock-ups)
    out = {"closest_xy_mm": round(1000.0 * float(xy[:, 0].min()), 1), "closed_at_step": None}
    closed = np.flatnonzero(closing)
    if len(closed):
        k = int(closed[0])
        out.update(
            closed_at_step=k,
            close_xy_mm=round(1000.0 * float(xy[k, 0]), 1),
            close_z_mm=round(1000.0 * float(tcp[k, 2] - caps[0, 2]), 1),
            nearest_at_close=int(xy[k].argmin()),
        )
    return out


def run_goal_episode(
    env: XArmPickEnv,
    policy: Ch7bPolicy,
    layout,
    click_rng: np.random.Generator,
    tracker: TrackerConfig,
    generator: torch.Generator,
    *,
    tracker_hz: int = 30,
    with_slots: bool = False,
    goal_pixel: str = "tracked",
) -> dict:
    """One trial; returns its outcome, steps, seconds and the tracker's record (with the slot
    record of every policy step when ``with_slots`` and the encoder is RepL).  ``goal_pixel``
    (``GOAL_PIXELS``) is the pixel the policy reads; the tracker runs and is recorded either way."""
    if goal_pixel not in GOAL_PIXELS:
        raise ValueError(f"goal_pixel must be one of {GOAL_PIXELS}, got {goal_pixel!r}")
    pixel_key = "target_px" if goal_pixel == "tracked" else "target_px_true"
    if tracker_hz % CONTROL_HZ:
        raise ValueError(f"tracker_hz must be a multiple of the {CONTROL_HZ} Hz control rate, got {tracker_hz}")
    stride = tracker_hz // CONTROL_HZ
    obs, info = env.reset(options={"layout": layout, "control_hz": float(tracker_hz)})
    caps = cap_centres(info["state"])  # where they stand before anything is picked
    observer, history = GoalObserver(tracker, click_rng), _History(policy.obs_horizon)
    planned: deque = deque()
    tracked, truth, tracking, act_seconds = [], [], [], []
    tcp, closing = [], []
    slots: dict[str, list] | None = None
    if with_slots and isinstance(policy.encoder, RePLModule):
        slots = {"slot_frames": [], "slot_target_px": [], "slot_caps_px": [], "slot_plans": []}
    frame, done = 0, False
    while not done:
        goal = observer.observe(obs["rgb"], env.project(info["state"]["cap_centre"]))
        tracked.append(goal["target_px"])
        truth.append(goal["target_px_true"])
        tracking.append(bool(goal["tracking"]))
        if frame % stride == 0:  # a policy step: the frame and pixel of this moment
            history.push(obs["rgb"], goal[pixel_key], observation_proprio(obs, policy.proprio_keys))
            if slots is not None:
                slots["slot_frames"].append(obs["rgb"])
                slots["slot_target_px"].append(goal["target_px"])
                slots["slot_caps_px"].append(cap_pixels(env, info["state"]))
                slots["slot_plans"].append(slot_plan(policy, obs["rgb"], goal[pixel_key]))
            if not planned:
                started = time.perf_counter()
                planned.extend(policy.act(*history.arrays(), generator=generator))
                act_seconds.append(time.perf_counter() - started)
            action = planned.popleft()
        obs, _, terminated, truncated, info = env.step(action)
        tcp.append(info["state"]["ee_pos"])
        closing.append(bool(info["state"]["closed"]))
        frame, done = frame + 1, terminated or truncated
    outcome = goal_outcome(env)
    tracked, truth = np.asarray(tracked), np.asarray(truth)
    trace = {"tracked_px": tracked, "true_px": truth, "tracking": np.asarray(tracking)}
    if slots is not None:
        trace.update({k: np.stack(v) for k, v in slots.items()})
        trace["patch_grid"] = np.asarray(policy.encoder.grid, dtype=np.int64)
        trace["patch_size"] = np.asarray(policy.encoder.patch_size, dtype=np.int64)
    return {
        "outcome": outcome,
        "success": outcome == PICKED,
        "policy_steps": int(-(-frame // stride)),
        "seconds": float(env.elapsed),
        "tracking_at_end": bool(tracking[-1]),
        "drift_px_mean": float(np.linalg.norm(tracked - truth, axis=1).mean()),
        **grasp_geometry(np.asarray(tcp), caps, np.asarray(closing)),
        "act_seconds": act_seconds,
        "trace": trace,
    }


def scene_digest(layout) -> str:
    """sha256 of one trial's scene (the target's and the neighbours' mock-ups and poses)."""
    return hashlib.sha256(layout_json(layout).encode()).hexdigest()


def restart_trial_noise(policy: Ch7bPolicy, seed: int, trial: int) -> torch.Generator:
    """The randomness of trial ``trial`` beside its scene, a function of the model's seed and the
    trial's index only: RepL's tie-breaking stream, the tracker's rand(), and the generator
    Diffusion Policy draws its initial noise from (returned)."""
    policy.seed_mesh(derived_seed(int(seed), _MESH_TAG, int(trial)))
    seed_tracker_noise(derived_seed(int(seed), _TRACKER_TAG, int(trial)))
    return make_generator(int(seed), _SAMPLING_TAG, int(trial))


def evaluate_ch7b(
    model_path: str | Path,
    out_json: str | Path,
    trace_path: str | Path | None,
    *,
    trials: int,
    episode_seed: int,
    max_seconds: float = 30.0,
    tracker_hz: int = 30,
    num_inference_steps: int | None = None,
    scene: GoalSceneConfig | None = None,
    tracker: TrackerConfig | None = None,
    track: bool = True,
    goal_pixel: str = "tracked",
    first_trial: int = 0,
    round_index: int = 0,
    plan: dict | None = None,
) -> dict:
    """Roll ``model_path`` out on the shared trials from ``first_trial`` on (one round of the
    evaluation, reap.core.rounds); write the round's record and, in the round that holds trial
    0, that trial's tracker trace.  ``goal_pixel="true"``: the policy reads the target's true
    pixel (a diagnosis, never a table row)."""
    policy, meta = load_policy(model_path)
    seed_everything(int(meta["seed"]), torch_threads=1)
    steps = set_inference_steps(policy.head, num_inference_steps)
    config = XArmPickConfig(max_seconds=float(max_seconds))
    scene, tracker = scene or GoalSceneConfig(), tracker or TrackerConfig()
    scenes = evaluation_scenes(config, scene, episode_seed, trials, first=first_trial)
    env = XArmPickEnv(config)
    wall0, results, first_trace = time.perf_counter(), [], None
    params = {
        "pipeline": meta["pipeline"], "trials": trials, "first_trial": int(first_trial),
        "episode_seed": episode_seed, "tracker_hz": tracker_hz, "goal_pixel": goal_pixel,
    }  # fmt: skip
    with maybe_tracked_run(
        track, chapter="ch7b", variant=meta["pipeline"], seed=meta["seed"], job="eval", params=params,
        inputs={"model": [str(model_path)]}, tags={"round": int(round_index)},
    ) as run:  # fmt: skip
        try:
            for offset, (layout, click_rng) in enumerate(scenes):
                i = int(first_trial) + offset
                generator = restart_trial_noise(policy, int(meta["seed"]), i)
                out = run_goal_episode(
                    env, policy, layout, click_rng, tracker, generator,
                    tracker_hz=tracker_hz, with_slots=i == 0, goal_pixel=goal_pixel,
                )  # fmt: skip
                first_trace = first_trace or out["trace"]
                results.append({"index": i, **{k: v for k, v in out.items() if k not in ("trace", "act_seconds")}})
        finally:
            env.close()
        outcomes = [r["outcome"] for r in results]
        summary = {
            "chapter": "ch7b",
            "pipeline": meta["pipeline"],
            "mode": policy.goal["mode"],
            "variant": f"{meta['pipeline']}/{policy.goal['mode']}",
            "frames": policy.frames,
            "seed": int(meta["seed"]),
            "model": str(model_path),
            "episode_seed": int(episode_seed),
            "scene_sha256": [scene_digest(layout) for layout, _ in scenes],
            "tracker_hz": int(tracker_hz),
            "goal_pixel": goal_pixel,
            "num_inference_steps": steps,
            "successes": [int(o == PICKED) for o in outcomes],
            "outcomes": outcomes,
            "trial_results": results,
            "wall_seconds": time.perf_counter() - wall0,
            **round_fields(round_index, first_trial, plan),
            "provenance": run.provenance,
            "train_provenance": meta.get("provenance"),
            "device": evaluated_on(policy),
        }
        summary.update(summarise(summary))
        run.log_metrics({k: summary[k] for k in ("success_rate", "wrong_mushroom_rate", "missed_rate")})
        atomic_write_text(out_json, json.dumps(summary, indent=2, sort_keys=True) + "\n")
        if trace_path and int(first_trial) == 0:
            atomic_write(trace_path, lambda tmp: np.savez_compressed(tmp, **first_trace))
        run.log_artifact(out_json)
    return summary
