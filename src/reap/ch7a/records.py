"""Chapter 7a's evaluation records: their aggregates, and how a model's rounds merge into its
eval.json (reap.core.rounds).  Light on imports: the merge job loads only this."""

from __future__ import annotations

from reap.core.rounds import RoundMerge, episodes_summary

summarise = episodes_summary


# How a model's rounds merge into its eval.json (reap.core.rounds.merge_round_records); the
# timings are each round's own: the merge keeps round 0's and lists every round's.
ROUND_MERGE = RoundMerge(
    per_scene=("successes", "steps", "initial_state_sha256"),
    summarise=summarise,
    volatile=("inference_ms_mean", "seconds", "provenance", "device"),
)
