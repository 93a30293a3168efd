"""Chapter 4: behavioural cloning of a picking motion in simulation (Table 4.2, Fig 4.5).

A floating Franka Panda gripper above one mushroom whose root is a 4-DOF spring that
fails by von Mises stress (``env``), a rule-based expert and Ornstein-Uhlenbeck random
trajectories (``expert``, ``ornstein_uhlenbeck``, ``data``), a VAE representation with an
MLP behavioural-cloning head trained in three stages (``models``, ``train``), tuned with
Optuna (``tune``), rolled out on shared episodes (``evaluate``) and tabulated against the
thesis (``analysis``); ``probe`` and ``pretraining_figure`` measure why pre-training on
random trajectories helps.  ``cli`` holds the ``reap ch4-*`` subcommands, ``config`` what the
workflow derives from ``config["ch4"]``.
"""

TITLE = "Chapter 4: behavioural cloning in simulation"
SUMMARY = (
    "VAE + MLP behavioural cloning in the PyBullet mushroom-picking environment "
    "(floating Panda gripper, spring-root mushroom with von Mises failure). "
    "Variants: expert-only vs random + expert pre-training, partial vs full "
    "randomisation, grayscale vs noisy depth input; three seeds each."
)
CAPTIONS = {
    "table_4_2": "Table 4.2",
    "fig_4_5": (
        "Fig 4.5: x, z position, yaw and finger squeezing force over time, expert (orange) "
        "and trained agent (cyan) on the same evaluation episode."
    ),
    "fig_4_pretraining": (
        "Pre-training on random trajectories: success beside Table 4.2, what a linear probe reads "
        "from the VAE's latent (the mushroom's offset from the gripper and the gripper's yaw) and "
        "its reconstruction error before and after the joint stage, the joint stage's BC loss, "
        "the random trajectories' coverage of the expert's states, and the settings trained with."
    ),
}
