"""Chapter 7a's findings (Table 7.1), tested by reap.core.findings.

The thesis's claim is one of non-inferiority: replacing the ResNet18 encoder by the RepL
module costs "in the order of 2-6%" of success.  Each RepL pipeline is tested against its
ResNet18 twin on every task, on the shared rollouts, with a margin of 10 points (the
thesis's largest gap, 6 points, plus room for a 50-rollout evaluation's noise).  That the
slots land on task-relevant regions is shown by Figs 7.6-7.9, not tested.
"""

from reap.ch7a.analysis import THESIS_TABLE_7_1, TWINS
from reap.ch7a.tasks import TASKS
from reap.core.findings import Within

# The thesis's evaluation of one model, for `reap plan`: Table 7.1: 50 rollouts per model.
THESIS_TRIALS = 50

MARGIN = 0.10
CLAIM = "The interpretable RepL costs at most 10 points of success against the ResNet18 encoder"

FINDINGS = [
    Within(
        f"5.{task}.{twin.lower()}",
        "ch7a",
        "7.1",
        CLAIM,
        f"{task}/{modified}",
        f"{task}/{twin}",
        MARGIN,
        THESIS_TABLE_7_1[modified][task],
        THESIS_TABLE_7_1[twin][task],
    )
    for task in TASKS
    for modified, twin in TWINS.items()
]
