"""Chapter 5's findings (Table 5.1), tested by reap.core.findings."""

from reap.ch5.analysis import THESIS_TABLE_5_1
from reap.core.findings import Comparison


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
    _beats("5.1.ve", "A variational bottleneck does not help the Dense head", "ConvDense", "ConvVEDense"),
]
