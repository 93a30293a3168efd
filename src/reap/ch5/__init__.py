"""Chapter 5: a rigid gripper picking mushroom mock-ups (Table 5.1, Figs 5.7-5.9), simulated.

The xArm6 scene with its eye-in-hand camera and five mock-ups on an adhesive root lives in
``reap.sims.xarm`` (chapter 7 reuses it).  Here: the rule-based expert (``expert``), the
demonstrations sub-sampled to 3 Hz (``data``, ``dataset``), the eight policies composed
from encoder x bottleneck x head (``models``), their training, tuning and evaluation on
shared trials (``train``, ``tune``, ``evaluate``), Table 5.1 and the figures
(``analysis``), and the data-scaling study (``scaling``).  ``cli`` holds the ``reap ch5-*``
subcommands, ``config`` what the workflow derives from ``config["ch5"]``.
"""

TITLE = "Chapter 5: rigid gripper and mock-ups (simulated analogue)"
SUMMARY = (
    "End-to-end policies on a simulated xArm6 with an eye-in-hand RGB camera and five "
    "mushroom mock-ups held by an adhesive root (mock-up 5 never seen in training). "
    "Eight architectures composed from an encoder (frozen ResNet18 or conv residual), a "
    "bottleneck (none, VQ, variational) and a head (Dense, BeT, Diffusion Policy), each "
    "fed the image and the gripper's height, yaw and opening; three seeds each, the same "
    "trials for every model, and the scripted expert on those trials as a reference row."
)
CAPTIONS = {
    "table_5_1": "Table 5.1",
    "fig_5_7": "Fig 5.7: end-effector trajectory of the expert and the trained agent on the same trial.",
    "fig_5_8": "Fig 5.8: success rate per mock-up (mean ± std over seeds); mock-up 5 is held out.",
    "fig_5_9": (
        "Fig 5.9: PCA of the embeddings the action head receives, with VQ (top) and without "
        "(bottom), coloured by episode step."
    ),
}
