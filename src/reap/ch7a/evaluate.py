"""Rollouts of a trained chapter-7a pipeline in robosuite: Table 7.1's success rates.

Every pipeline and seed of a task is rolled out from the same initial states: episode i
starts from the scene that ``derived_seed(episode_seed, i)`` places (``seed_reset``), so two
pipelines' outcomes pair up episode by episode (the paired tests of ``reap.core.stats``).
Each eval.json records the sha256 of every episode's initial simulator state, which is
what makes that pairing checkable.  The policy's own randomness (Diffusion Policy's initial
noise, RepL's tie-breaking noise) restarts from the model's seed and the episode's index
before every episode, so an episode's outcome does not depend on which episodes ran before
it in the same job: a round of episodes (reap.core.rounds) gives what one job would.

As robomimic's ``run_rollout`` does, an episode succeeds when the task's own check
(``env._check_success``: the cube lifted, the can in its bin, the nut on its peg) holds
after a step, within ``horizon`` steps (robomimic's 400 for all three tasks).  The policy
sees what it was trained on: both cameras and the proprioception over its last
``obs_horizon`` frames (the first frame repeated at the start, as training pads); it plans
``exec_horizon`` actions (BeT 1, Diffusion Policy 8), which run open loop before it plans
again.

The first episode is also written as a trace for the slot figures: both cameras' frames
and, for RepL encoders, each slot's transport weights over the patches.  eval.json (and
the MLflow run) carry the observation file's ``data_source``, which Table 7.1 and the
findings read, and the ``device`` the policy ran on.
"""

from __future__ import annotations

import hashlib
import json
import logging
import sys
import time
from collections import deque
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from reap.ch7a.env import CAMERAS, flat_state, make_env, seed_reset
from reap.ch7a.models.policy import CAMERA_KEYS, PROPRIO_KEYS, Ch7aPolicy
from reap.ch7a.observations import observation
from reap.ch7a.records import summarise
from reap.ch7a.source import data_source
from reap.ch7a.train import load_policy
from reap.core.hdf5 import open_readable
from reap.core.io import atomic_write, atomic_write_text
from reap.core.nn.heads import set_inference_steps
from reap.core.nn.repl import RePLModule
from reap.core.provenance import evaluation_provenance
from reap.core.rounds import round_fields
from reap.core.seeding import derived_seed, make_generator, seed_everything
from reap.core.tracking import maybe_tracked_run

log = logging.getLogger(__name__)
_EPISODE_TAG, _SAMPLING_TAG, _MESH_TAG = 0x7AE0, 0x7A5A, 0x7A3E


def episode_seeds(episode_seed: int, episodes: int, first: int = 0) -> list[int]:
    """The initial-state seeds of the shared evaluation episodes ``first`` .. ``first + episodes - 1``."""
    return [derived_seed(int(episode_seed), _EPISODE_TAG, i) for i in range(int(first), int(first) + int(episodes))]


def restart_policy_noise(policy: Ch7aPolicy, seed: int, episode: int) -> torch.Generator:
    """The policy's noise for episode ``episode``: RepL's tie-breaking streams reseeded, and
    the sampling generator Diffusion Policy draws its initial noise from, both a function of
    the model's seed and the episode's index only."""
    policy.seed_mesh(derived_seed(int(seed), _MESH_TAG, int(episode)))
    return make_generator(int(seed), _SAMPLING_TAG, int(episode))


def state_digest(env) -> str:
    return hashlib.sha256(flat_state(env).tobytes()).hexdigest()


@torch.no_grad()
def slot_plans(policy: Ch7aPolicy, frame: dict) -> dict[str, np.ndarray]:
    """Each RepL camera's transport plan (patches, slots) for one observation frame.  The
    tie-breaking noise's stream is restored afterwards, so taking the plans for the figures
    leaves the rollout as it would have been."""
    out = {}
    for cam in CAMERA_KEYS:
        encoder = policy.encoders[cam]
        if isinstance(encoder, RePLModule):
            state = encoder.generator.get_state() if encoder.generator is not None else None
            image = torch.from_numpy(np.ascontiguousarray(frame[cam])).permute(2, 0, 1).float().div(255.0)[None]
            out[cam] = encoder.encode(image)[1][0].numpy().astype(np.float32)
            if state is not None:
                encoder.generator.set_state(state)
    return out


class FrameHistory:
    """The policy's last ``length`` observation frames, the first repeated until there are enough."""

    def __init__(self, first: dict, length: int):
        self.frames = deque([first] * length, maxlen=length)

    def push(self, frame: dict) -> None:
        self.frames.append(frame)

    def images(self) -> dict[str, np.ndarray]:
        return {cam: np.stack([f[cam] for f in self.frames]) for cam in CAMERA_KEYS}

    def proprio(self) -> np.ndarray:
        return np.stack([np.concatenate([f[k] for k in PROPRIO_KEYS]) for f in self.frames])


def run_episode(env, policy: Ch7aPolicy, seed: int, horizon: int, generator, *, trace: dict | None = None) -> dict:
    """One rollout from the initial state ``seed`` places; ``trace`` collects frames and slot plans."""
    frame = observation(seed_reset(env, seed))
    initial = state_digest(env)
    history = FrameHistory(frame, policy.obs_horizon)
    planned: deque = deque()
    success, steps, act_seconds = False, 0, []
    while steps < int(horizon):
        steps += 1
        if trace is not None:
            trace["frames"].append({cam: frame[cam] for cam in CAMERA_KEYS})
            trace["plans"].append(slot_plans(policy, frame))
        if not planned:
            started = time.perf_counter()
            planned.extend(policy.act(history.images(), history.proprio(), generator=generator))
            act_seconds.append(time.perf_counter() - started)
        frame = observation(env.step(planned.popleft())[0])
        history.push(frame)
        if env._check_success():
            success = True
            break
    return {"success": success, "steps": steps, "initial_state_sha256": initial, "act_seconds": act_seconds}


def write_trace(trace: dict, path: Path, policy: Ch7aPolicy) -> None:
    """Episode 0's frames {camera: (T, H, W, 3)} and, per RepL camera, its plans (T, patches, slots)
    with the patch grid (rows, columns) and patch size in pixels (zeros for a ResNet18 pipeline)."""
    arrays = {f"frames_{cam}": np.stack([f[cam] for f in trace["frames"]]) for cam in CAMERA_KEYS}
    for cam in trace["plans"][0] if trace["plans"] else ():
        arrays[f"plan_{cam}"] = np.stack([p[cam] for p in trace["plans"]])
    repl = [e for e in policy.encoders.values() if isinstance(e, RePLModule)]
    arrays["patch_grid"] = np.asarray(repl[0].grid if repl else (0, 0), dtype=np.int64)
    arrays["patch_size"] = np.asarray(repl[0].patch_size if repl else 0, dtype=np.int64)
    atomic_write(path, lambda tmp: np.savez_compressed(tmp, **arrays))


def evaluate_ch7a(
    model_path: str | Path,
    obs_path: str | Path,
    out_json: str | Path,
    trace_path: str | Path | None,
    *,
    episodes: int,
    episode_seed: int,
    horizon: int,
    num_inference_steps: int | None = None,
    track: bool = True,
    first_episode: int = 0,
    round_index: int = 0,
    plan: dict | None = None,
) -> dict:
    """Roll ``model_path`` out on the shared episodes of its task from ``first_episode`` on (one
    round of the evaluation, reap.core.rounds); write the round's record and, in the round that
    holds episode 0, that episode's trace.

    The environment is made from the training file's ``env_args``, as robomimic evaluates
    a policy in the environment its dataset was recorded in.
    """
    policy, meta = load_policy(model_path)
    seed_everything(int(meta["seed"]), torch_threads=1)
    steps_used = set_inference_steps(policy.head, num_inference_steps)
    with open_readable(obs_path) as f:
        env_args = json.loads(f["data"].attrs["env_args"])
    source = data_source(obs_path)
    seeds = episode_seeds(episode_seed, episodes, first=first_episode)
    task, pipeline = meta["task"], meta["pipeline"]
    results, trace = [], {"frames": [], "plans": []}
    params = {"task": task, "pipeline": pipeline, "episodes": episodes, "first_episode": int(first_episode),
              "episode_seed": episode_seed, "horizon": horizon, "num_inference_steps": steps_used,
              "data_source": source}  # fmt: skip
    with maybe_tracked_run(
        track, chapter="ch7a", variant=f"{task}-{pipeline}", seed=int(meta["seed"]), job="evaluate",
        params=params, inputs={"model": [model_path]}, tags={"round": int(round_index)},
    ) as run:  # fmt: skip
        run.set_tags({"data_source": source["kind"]})
        env = make_env(env_args, cameras=CAMERAS, image_size=policy.image_size)
        wall0 = time.perf_counter()
        try:
            for i, seed in enumerate(tqdm(seeds, desc=f"rollouts {task} {pipeline}", unit="ep", file=sys.stderr)):
                index = int(first_episode) + i
                sampling = restart_policy_noise(policy, int(meta["seed"]), index)
                results.append(run_episode(env, policy, seed, horizon, sampling, trace=trace if index == 0 else None))
        finally:
            env.close()
        successes = [int(r["success"]) for r in results]
        act = np.concatenate([r["act_seconds"] for r in results])
        record = {
            "chapter": "ch7a",
            "task": task,
            "pipeline": pipeline,
            "variant": f"{task}/{pipeline}",
            "seed": int(meta["seed"]),
            "data_source": source,
            "episode_seed": int(episode_seed),
            "horizon": int(horizon),
            "num_inference_steps": steps_used,
            "successes": successes,
            "steps": [r["steps"] for r in results],
            "initial_state_sha256": [r["initial_state_sha256"] for r in results],
            "inference_ms_mean": float(act.mean() * 1e3) if act.size else None,
            "seconds": time.perf_counter() - wall0,
            **round_fields(round_index, first_episode, plan),
            **evaluation_provenance(run, meta, model=policy),
        }
        record.update(summarise(record))
        run.log_metrics(
            {"success_rate": record["success_rate"], "inference_ms_mean": record["inference_ms_mean"] or 0.0}
        )
        if trace_path and int(first_episode) == 0:
            write_trace(trace, Path(trace_path), policy)
        atomic_write_text(Path(out_json), json.dumps(record, indent=2, sort_keys=True) + "\n")
        run.log_artifact(out_json)
    log.info("%s %s seed %d: %d/%d", task, pipeline, record["seed"], sum(successes), len(successes))
    return record
