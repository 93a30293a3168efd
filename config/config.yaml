# Default profile: every chapter-4 table and figure on a laptop CPU, well under an hour
# on 2 cores. Same keys as config/smoke.yaml and config/paper.yaml; only sizes differ.
#   snakemake --cores all

mlflow:
  # null: sqlite:///results/mlflow.db (MLFLOW_TRACKING_URI, when set, wins).
  tracking_uri: null

# Training seeds: every variant is trained and evaluated once per seed.
seeds: [0, 1, 2]

# Optuna search: one study per (chapter, variant), resumable, seeded TPE sampler.
# The best parameters go to results/<chapter>/<variant>/tuned.yaml, which training reads.
tune:
  enabled: true
  storage: null           # null: sqlite:///results/optuna.db (a shared RDB URL serves several machines)
  seed: 0
  pruner: median          # median | hyperband | none (on the per-epoch validation loss)
  objective: val_loss     # val_loss (offline) | rollout (success on validation episodes)
  rollout:                # used only with objective: rollout
    episodes: 5
    episode_seed: 54321   # validation episodes: never the evaluation episodes
    max_steps: 200
  ch4:
    n_trials: 4
    trial_epochs: {random_vae: 1, expert_vae: 2, joint: 4}   # null: the full ch4.train epochs
    space:
      lr: {type: float, low: 3.0e-4, high: 3.0e-3, log: true}
      latent_dim: {type: int, low: 16, high: 64, step: 16}
      kl_weight: {type: float, low: 0.1, high: 4.0, log: true}

ch4:
  data:
    seed: 1000            # base seed of data generation; shard seeds derive from it
    expert_episodes: 60   # per randomisation (partial, full), split over the shards
    random_episodes: 60   # Ornstein-Uhlenbeck trajectories, per randomisation
    shards: 4             # HDF5 files (parallel jobs) per randomisation and kind
    max_steps: 200
  train:
    batch_size: 64
    lr: 1.0e-3
    latent_dim: 32
    kl_weight: 1.0
    hidden: [256, 256]
    epochs:
      random_vae: 4       # stage 1 (random_expert variants only)
      expert_vae: 4       # stage 2
      joint: 8            # stage 3: encoder + BC head on L_BC
    threads: 1
  eval:
    episodes: 20          # rollouts per trained model (thesis: 50)
    episode_seed: 12345   # the same evaluation episodes for every variant
    max_steps: 200
  figure:                 # Fig 4.5: this agent beside the expert, first evaluation episode
    variant: random_expert-partial-gray
    seed: 0
  variants:
    expert_only-partial-gray:
      approach: expert_only
      randomisation: partial
      observation: gray
    expert_only-full-gray:
      approach: expert_only
      randomisation: full
      observation: gray
    random_expert-partial-gray:
      approach: random_expert
      randomisation: partial
      observation: gray
    random_expert-full-gray:
      approach: random_expert
      randomisation: full
      observation: gray
    expert_only-partial-depth:
      approach: expert_only
      randomisation: partial
      observation: depth
    expert_only-full-depth:
      approach: expert_only
      randomisation: full
      observation: depth
    random_expert-partial-depth:
      approach: random_expert
      randomisation: partial
      observation: depth
    random_expert-full-depth:
      approach: random_expert
      randomisation: full
      observation: depth
