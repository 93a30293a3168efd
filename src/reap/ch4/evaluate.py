"""Chapter-4 evaluation: roll a trained policy on the shared evaluation episodes."""

from __future__ import annotations

import numpy as np
from tqdm import tqdm

from reap.ch4.expert import ScriptedExpert
from reap.ch4.records import summarise
from reap.ch4.rollout import episode_trace, make_env, run_episode
from reap.core.io import write_json_atomic, write_trace_atomic
from reap.core.provenance import evaluation_provenance
from reap.core.rollout import shared_episode_rngs
from reap.core.rounds import round_fields
from reap.core.seeding import seed_everything


def policy_controller(policy):
    """Wrap a learned policy as a controller (image in, action out)."""

    def control(obs: dict, _state: dict) -> np.ndarray:
        return policy.act(obs[policy.obs_key])

    return control


def evaluate_policy(
    *,
    variant: str,
    model_path: str,
    randomisation: str,
    episodes: int,
    episode_seed: int,
    max_steps: int,
    out: str,
    trace: str | None,
    seed: int,
    observation: str | None = None,
    first_episode: int = 0,
    round_index: int = 0,
    plan: dict | None = None,
) -> dict:
    """Success rate of a policy on `episodes` shared episodes from ``first_episode`` on (one
    round of the evaluation, reap.core.rounds); writes its record (``out``) and, in the round
    that holds episode 0, that episode's trace (``trace``, Fig 4.5).

    The environment thresholds the close trigger at 0.1 (EnvConfig.close_threshold), as the
    thesis does at rollout.  Success = outrooted, lifted and still held.
    """
    from reap.ch4.models.vae_bc import Policy, load_checkpoint
    from reap.core.tracking import tracked_run

    seed_everything(seed, torch_threads=1)
    checkpoint = load_checkpoint(model_path)
    policy = Policy.from_checkpoint(checkpoint)
    approach = checkpoint.get("meta", {}).get("spec", {}).get("approach")
    env = make_env(randomisation, max_steps)
    controller = policy_controller(policy)
    successes, steps, act_ms, first = [], [], [], None
    params = {
        "model": model_path,
        "randomisation": randomisation,
        "episodes": episodes,
        "first_episode": int(first_episode),
        "episode_seed": episode_seed,
        "max_steps": max_steps,
        "observation": policy.obs_key,
    }
    with tracked_run(
        chapter="ch4",
        variant=variant,
        seed=seed,
        job="eval",
        params=params,
        inputs={"model": [model_path]},
        tags={"round": int(round_index)},
    ) as run:
        rngs = shared_episode_rngs(episode_seed, episodes, first=first_episode)
        for rng in tqdm(rngs, desc=f"eval {variant} s{seed}", unit="episode"):
            episode = run_episode(env, controller, rng, record_images=False)
            first = first or episode
            successes.append(int(episode["success"]))
            steps.append(episode["steps"])
            act_ms.extend((episode["act_seconds"] * 1000).tolist())
        result = {
            "chapter": "ch4",
            "variant": variant,
            "seed": seed,
            "randomisation": randomisation,
            "approach": approach,
            "observation": observation or policy.obs_key,
            "episode_seed": episode_seed,
            "max_steps": max_steps,
            "successes": successes,
            "steps": steps,
            "inference_ms_mean": float(np.mean(act_ms)),
            "inference_ms_p95": float(np.percentile(act_ms, 95)),
            **round_fields(round_index, first_episode, plan),
            **evaluation_provenance(run, checkpoint.get("meta"), model=policy.model),
        }
        result.update(summarise(result))
        run.log_metrics(
            {
                "success_rate": result["success_rate"],
                "inference_ms_mean": result["inference_ms_mean"],
                "mean_steps": float(np.mean(steps)),
            }
        )
        write_json_atomic(out, result)
        if trace and int(first_episode) == 0:
            agent_trace = episode_trace(first, env.config.control_hz)
            agent_trace["success"] = np.array(first["success"])
            write_trace_atomic(trace, agent_trace)
        run.log_artifact(out)
    env.close()
    return result


def expert_trace(*, randomisation: str, episode_seed: int, max_steps: int, out: str) -> dict:
    """The scripted expert on the first shared evaluation episode (the reference of Fig 4.5)."""
    env = make_env(randomisation, max_steps)
    expert = ScriptedExpert(max_linear_speed=env.config.max_linear_speed, grasp_force=env.config.finger_force_limit)
    episode = run_episode(
        env, lambda _obs, state: expert.act(state), shared_episode_rngs(episode_seed, 1)[0], record_images=False
    )
    trace = episode_trace(episode, env.config.control_hz)
    trace["success"] = np.array(episode["success"])
    write_trace_atomic(out, trace)
    env.close()
    return {"success": episode["success"], "steps": episode["steps"]}
