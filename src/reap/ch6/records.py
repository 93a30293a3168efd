"""Chapter 6's evaluation records: their aggregates (success per cluster size, failure causes,
errors), and how a model's rounds merge into its eval.json (reap.core.rounds).  Light on
imports: the merge job loads only this."""

from __future__ import annotations

import numpy as np

from reap.ch6.causes import count_causes
from reap.ch6.servoing import CLUSTER_SIZES
from reap.core.rounds import RoundMerge


def _breakdowns(results: list[dict]) -> tuple[dict, dict]:
    per_size = {}
    for n in CLUSTER_SIZES:
        hits = [int(r["success"]) for r in results if r["n_mushrooms"] == n]
        per_size[str(n)] = {
            "trials": len(hits),
            "successes": int(sum(hits)),
            "success_rate": float(np.mean(hits)) if hits else None,
        }
    causes = count_causes(results)
    return per_size, causes


def trial_summary(results: list[dict]) -> dict:
    """The per-trial outcomes and their breakdowns, as eval.json holds them."""
    per_size, causes = _breakdowns(results)
    successes = [int(r["success"]) for r in results]
    return {
        "trials": len(results),
        "successes": successes,
        "cluster_sizes": [r["n_mushrooms"] for r in results],
        "causes_per_trial": [r["cause"] for r in results],
        "trial_results": results,
        "success_rate": float(np.mean(successes)) if successes else None,
        "per_cluster_size": per_size,
        "causes": causes,
        "stopped": sum(r["stopped"] for r in results),
        "mean_abs_xy_error_mm": float(np.mean([r["xy_error"] for r in results]) * 1e3) if results else None,
        "mean_abs_z_error_mm": float(np.mean([abs(r["z_error"]) for r in results]) * 1e3) if results else None,
    }


def summarise(record: dict) -> dict:
    """The aggregates of an evaluation record, from its trial results (a round's, or the
    rounds' merged: reap.core.rounds)."""
    return trial_summary(record["trial_results"])


# How a model's rounds merge into its eval.json (reap.core.rounds.merge_round_records); the
# timings are each round's own: the merge keeps round 0's and lists every round's.
ROUND_MERGE = RoundMerge(
    per_scene=("successes", "cluster_sizes", "causes_per_trial", "trial_results"),
    summarise=summarise,
    volatile=("inference_ms_batch1", "act_ms_mean", "wall_seconds", "provenance", "device"),
)
