"""Chapter 6's findings (Table 6.2), tested by reap.core.findings."""

from reap.ch6.analysis import THESIS_TABLE_6_2
from reap.core.findings import Comparison, MostFailures

# The thesis's evaluation of one model, for `reap plan`: Table 6.2: 50 trials.
THESIS_TRIALS = 50


def _beats(finding_id: str, better: str, worse: str) -> Comparison:
    return Comparison(
        finding_id,
        "ch6",
        "6.2",
        "vq-rec > vq-norec > cnn-c2f > yolo-vs",
        better,
        worse,
        THESIS_TABLE_6_2[better][2],
        THESIS_TABLE_6_2[worse][2],
    )


FINDINGS = [
    _beats("4.a", "vq-rec", "vq-norec"),
    _beats("4.b", "vq-norec", "cnn-c2f"),
    _beats("4.c", "cnn-c2f", "yolo-vs"),
    MostFailures(
        "4.z",
        "ch6",
        "6.2",
        "The failures of the approaches below vq-rec are mostly z errors",
        ("vq-norec", "cnn-c2f", "yolo-vs"),
        "z",
    ),
]
