"""Chapter 4's findings (Table 4.2), tested by reap.core.findings."""

from reap.ch4.analysis import THESIS_TABLE_4_2
from reap.core.findings import Comparison

# The thesis's evaluation of one model, for `reap plan`: Table 4.2: 50 rollouts per model.
THESIS_TRIALS = 50


def _thesis(approach: str, randomisation: str) -> float:
    return THESIS_TABLE_4_2[(approach, randomisation, "gray")] / 100.0


FINDINGS = [
    Comparison(
        "1",
        "ch4",
        "4.2",
        "Random-trajectory pre-training helps under full randomisation",
        "random_expert-full-gray",
        "expert_only-full-gray",
        _thesis("random_expert", "full"),
        _thesis("expert_only", "full"),
    ),
    Comparison(
        "1.partial",
        "ch4",
        "4.2",
        "Random-trajectory pre-training helps under partial randomisation",
        "random_expert-partial-gray",
        "expert_only-partial-gray",
        _thesis("random_expert", "partial"),
        _thesis("expert_only", "partial"),
    ),
]
