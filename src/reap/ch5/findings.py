"""Chapter 5's findings (Table 5.1), tested by reap.core.findings.

Findings 2 and 3 are claims that one variant beats another.  Finding 5.1.ve ("a variational
bottleneck does not help the Dense head") is one of non-inferiority: adding the VE gains at
most a margin, i.e. ConvDense succeeds at most ``VE_MARGIN`` less often than ConvVEDense.  Equal
success supports it; as a superiority test it could only ever come out unresolved.
"""

from reap.ch5.analysis import THESIS_TABLE_5_1
from reap.core.findings import Comparison, Within

# The thesis's evaluation of one model, for `reap plan`: Table 5.1: 50 trials per model and seed, 10 per mock-up.
THESIS_TRIALS = 50

VE_MARGIN = 0.10  # as chapter 7a's: the thesis's own gap (5 points) plus room for evaluation noise


def _beats(finding_id: str, claim: str, better: str, worse: str) -> Comparison:
    return Comparison(
        finding_id, "ch5", "5.1", claim, better, worse, THESIS_TABLE_5_1[better][2], THESIS_TABLE_5_1[worse][2]
    )


VQ_IMPROVES = "VQ improves the head it is added to"
DENSE_BEATS = "ConvVQDense beats the BeT and DP variants"

FINDINGS = [
    _beats("2.bet", VQ_IMPROVES, "ConvVQBeT", "ConvBeT"),
    _beats("2.dp", VQ_IMPROVES, "ConvVQDP", "ConvDP"),
    _beats("2.dense", VQ_IMPROVES, "ConvVQDense", "ConvDense"),
    *[
        _beats(f"3.{other}", DENSE_BEATS, "ConvVQDense", other)
        for other in ("VanillaBeT", "ConvBeT", "ConvVQBeT", "ConvDP", "ConvVQDP")
    ],
    Within(
        "5.1.ve",
        "ch5",
        "5.1",
        f"A variational bottleneck does not help the Dense head (gains at most {100 * VE_MARGIN:.0f} points)",
        "ConvDense",
        "ConvVEDense",
        VE_MARGIN,
        THESIS_TABLE_5_1["ConvDense"][2],
        THESIS_TABLE_5_1["ConvVEDense"][2],
    ),
]
