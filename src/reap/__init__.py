"""reap: a reproducibility pipeline for imitation learning of mushroom-picking motions.

Importing reap registers its simulated tasks with Gymnasium::

    import gymnasium, reap
    env = gymnasium.make("reap/MushroomPick-v0")     # chapter 4 (config=reap.ch4.env.EnvConfig(...))
    env = gymnasium.make("reap/XArmPick-v0")         # chapter 5 (config=reap.sims.xarm.pick.XArmPickConfig(...))
    env = gymnasium.make("reap/GantryPick-v0")       # chapter 6 (config=reap.ch6.env.GantryPickConfig(...))
"""

__version__ = "0.1.0"

# Gymnasium id -> entry point; the modules load only when an env is made.
GYM_ENVS = {
    "reap/MushroomPick-v0": "reap.ch4.env:MushroomPickEnv",
    "reap/XArmPick-v0": "reap.sims.xarm.pick:XArmPickEnv",
    "reap/GantryPick-v0": "reap.ch6.env:GantryPickEnv",
}


def _register_gym_envs() -> None:
    try:
        import gymnasium
    except ImportError:  # the package's own modules need gymnasium; this keeps `import reap` light
        return
    for env_id, entry_point in GYM_ENVS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=entry_point)


_register_gym_envs()
