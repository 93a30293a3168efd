"""Chapter 7b's evaluation records: their aggregates (picked, wrong mushroom, missed; the scenes'
digest), and how a model's rounds merge into its eval.json (reap.core.rounds).  Light on
imports: the merge job loads only this."""

from __future__ import annotations

import hashlib

import numpy as np

from reap.ch7b.scene import MISSED, PICKED, WRONG
from reap.core.rounds import RoundMerge


def scenes_digest(scene_digests) -> str:
    """sha256 of the trials' scenes, from each trial's: the table refuses to pair evaluations
    whose scenes differ."""
    return hashlib.sha256("\n".join(scene_digests).encode()).hexdigest()


def summarise(record: dict) -> dict:
    """The aggregates of an evaluation record, from its per-trial lists (a round's, or the
    rounds' merged: reap.core.rounds)."""
    outcomes = record["outcomes"]
    rate = lambda kind: float(np.mean([o == kind for o in outcomes])) if outcomes else None  # noqa: E731
    return {
        "trials": len(outcomes),
        "scenes_sha256": scenes_digest(record["scene_sha256"]),
        "success_rate": rate(PICKED),
        "wrong_mushroom_rate": rate(WRONG),
        "missed_rate": rate(MISSED),
    }


# How a model's rounds merge into its eval.json (reap.core.rounds.merge_round_records).
ROUND_MERGE = RoundMerge(
    per_scene=("successes", "outcomes", "trial_results", "scene_sha256"),
    summarise=summarise,
    volatile=("wall_seconds", "provenance", "device"),
)
