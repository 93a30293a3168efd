"""Chapter 7b's finding (Tables 7.2 and 7.3), tested by reap.core.findings.

Finding 6: with the target pixel given as coordinates after the image embedding,
ModifiedDP (the RepL module) far outperforms DP (ResNet18): 87.5% against 12.5% in the
thesis's simulation, 88% against 20% on its robot.  Tested on the shared simulated trials.
"""

from reap.ch7b.analysis import THESIS_TABLE_7_2
from reap.core.findings import Comparison

# The thesis's evaluation of one model, for `reap plan`: Table 7.2: 40 simulated trials (its percentages are multiples of 2.5).
THESIS_TRIALS = 40

FINDINGS = [
    Comparison(
        "6",
        "ch7b",
        "7.2",
        "With pixel coordinates, ModifiedDP far outperforms DP",
        "ModifiedDP/coords",
        "DP/coords",
        THESIS_TABLE_7_2["ModifiedDP"]["coords"],
        THESIS_TABLE_7_2["DP"]["coords"],
    )
]
