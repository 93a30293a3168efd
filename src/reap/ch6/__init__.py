"""Chapter 6: one-shot visual servoing with a soft gripper (Table 6.2, Figs 6.8-6.10), simulated.

A PyBullet gantry with a soft three-finger gripper and clusters of 2-5 mushrooms
(``env``, ``gripper``, ``clusters``), the expert demonstration that is replayed after
servoing (``expert``, ``replay``), the conical-spiral trajectories the servoing models
learn from (``spiral``, ``data``, ``dataset``), the models (``models``), their training,
tuning and closed-loop evaluation (``train``, ``train_detector``, ``tune``, ``evaluate``,
``servoing``, ``predictors``), the grasp envelope the failure causes are read against
(``envelope``, ``causes``) and Table 6.2 with the figures (``analysis``).  ``cli``
holds the ``reap ch6-*`` subcommands, ``config`` what the workflow derives from
``config["ch6"]``.
"""

TITLE = "Chapter 6: one-shot visual servoing (simulated analogue)"
SUMMARY = (
    "A PyBullet gantry (x, y, z and twist) with a soft three-finger gripper whose fingers "
    "bend along their length and drift, an in-palm camera and clusters of 2-5 mushrooms. Servoing models learn the "
    "target's position from conical-spiral trajectories; after servoing to within 1 mm, "
    "the grasp-twist-lift of one expert demonstration is replayed. yolo-vs centres a "
    "trained detector's box instead. Three seeds each, the same trials for every approach."
)
CAPTIONS = {
    "table_6_2": "Table 6.2",
    "table_6_2_causes": "Table 6.2, failures by cause",
    "fig_6_8": "Fig 6.8: offline target-position predictions on the expert demonstration beside the truth.",
    "fig_6_9": "Fig 6.9: the expert's and an agent's rollout from the same start.",
    "fig_6_10": "Fig 6.10: t-SNE (perplexity 5) of the embeddings of the expert demonstration's frames.",
    "fig_6_envelope": "The simulated gripper's grasp envelope: success of the replayed grasp vs the servo end "
    "point's offset from the grasp point, beside the thesis's account of the real gripper.",
}
