"""Chapter 5's evaluation records: their aggregates (success, per mock-up), and how a model's
rounds merge into its eval.json (reap.core.rounds).  Light on imports: the merge job loads only
this."""

from __future__ import annotations

import numpy as np

from reap.core.rounds import RoundMerge
from reap.sims.xarm.mockups import HELD_OUT_MOCKUP, MOCKUPS


def _per_mockup(results: list[dict]) -> dict:
    out = {}
    for mid in sorted(MOCKUPS):
        hits = [int(r["success"]) for r in results if r["mockup_id"] == mid]
        out[str(mid)] = {
            "trials": len(hits),
            "successes": int(sum(hits)),
            "success_rate": float(np.mean(hits)) if hits else None,
            "held_out": mid == HELD_OUT_MOCKUP,
        }
    return out


def summarise(record: dict) -> dict:
    """The aggregates of an evaluation record, from its per-trial lists (a round's, or the
    rounds' merged: reap.core.rounds)."""
    successes, results = record["successes"], record["trial_results"]
    return {
        "trials": len(results),
        "success_rate": float(np.mean(successes)) if successes else None,
        "per_mockup": _per_mockup(results),
    }


# How a model's rounds merge into its eval.json (reap.core.rounds.merge_round_records); the
# timings are each round's own: the merge keeps round 0's and lists every round's.
ROUND_MERGE = RoundMerge(
    per_scene=("successes", "mockup_ids", "trial_results"),
    summarise=summarise,
    volatile=("inference_ms_batch1", "inference_ms_per_step", "act_ms_mean", "wall_seconds", "provenance", "device"),
)
