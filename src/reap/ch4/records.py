"""Chapter 4's evaluation records: their aggregates, and how a model's rounds merge into its
eval.json (reap.core.rounds).  Light on imports: the merge job loads only this."""

from __future__ import annotations

from reap.core.rounds import RoundMerge, episodes_summary

summarise = episodes_summary


# How a model's rounds merge into its eval.json (reap.core.rounds.merge_round_records).
# The inference times are each round's own (timings); the merge keeps round 0's and lists
# every round's under ``rounds``.
ROUND_MERGE = RoundMerge(
    per_scene=("successes", "steps"),
    summarise=summarise,
    volatile=("inference_ms_mean", "inference_ms_p95", "provenance", "device"),
)
