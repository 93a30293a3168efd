# Paper profile: the thesis's scale (chapter 4: about 80,000 images per training pass;
# chapter 5: 400 demonstrations; chapter 6: 17 spirals of ~981 pairs and the thesis's
# network sizes; the thesis's trials per model: 50, chapter 7b's simulation 40). For a GPU
# workstation or a cluster.
#   snakemake --configfile config/paper.yaml --cores all

mlflow:
  # null: sqlite:///results/mlflow.db (MLFLOW_TRACKING_URI, when set, wins).
  tracking_uri: null

# Where models train, tune and evaluate. auto: the GPU where torch sees one, else the CPU;
# cuda: a GPU (on SLURM these jobs then request one); cpu: exact determinism.
device: auto

# SLURM only (profiles/slurm): partition and account of every job, and the
# partition of the GPU jobs when device is cuda. null: SLURM's defaults.
cluster:
  partition: null
  account: null
  gpu_partition: null

# Training seeds: every variant is trained and evaluated once per seed.
seeds: [0, 1, 2]

# Optuna search: one study per (chapter, variant), resumable, seeded TPE sampler.
# The best parameters go to results/<chapter>/<variant>/tuned.yaml, which training reads.
tune:
  enabled: true
  storage: null           # null: sqlite:///results/optuna.db (a shared RDB URL serves several machines)
  workers: 1              # tune jobs per study at once (several: a postgresql:// storage)
  batch: 1                # trials proposed together; the result depends on this, not on workers
  seed: 0
  pruner: median          # median | hyperband | none (on the per-epoch validation loss)
  objective: val_loss     # val_loss (offline) | rollout (success on validation episodes)
  rollout:                # used only with objective: rollout
    episodes: 10
    episode_seed: 54321   # validation episodes: never the evaluation episodes
    max_steps: 200
  ch4:
    n_trials: 25
    trial_epochs: {random_vae: 5, expert_vae: 5, joint: 10}   # null: the full ch4.train epochs
    space:
      lr: {type: float, low: 3.0e-4, high: 3.0e-3, log: true}
      latent_dim: {type: int, low: 16, high: 64, step: 16}
      kl_weight: {type: float, low: 0.1, high: 4.0, log: true}
  ch5:
    n_trials: 25
    trial_epochs: 10       # null: the full ch5.train.epochs
    objective: val_action_mse   # comparable across BeT bin counts (val_loss is not)
    space:                # the thesis tuned approach-specific settings, such as BeT's bins
      VanillaBeT:
        head.n_bins: {type: int, low: 8, high: 48, step: 8}
      ConvBeT:
        head.n_bins: {type: int, low: 8, high: 48, step: 8}
      ConvVQBeT:
        head.n_bins: {type: int, low: 8, high: 48, step: 8}
  ch6:
    n_trials: 25
    trial_epochs: 5       # null: the approach's own epochs
    space:                # objective: validation target-position error (mm)
      vq-rec:
        train.lr: {type: float, low: 3.0e-4, high: 3.0e-3, log: true}
        loss.beta: {type: float, low: 0.05, high: 1.0, log: true}
        loss.lambda_rec: {type: float, low: 0.1, high: 3.0, log: true}
      vq-norec:
        train.lr: {type: float, low: 3.0e-4, high: 3.0e-3, log: true}
        loss.beta: {type: float, low: 0.05, high: 1.0, log: true}
      cnn-c2f:
        train.lr: {type: float, low: 3.0e-4, high: 3.0e-3, log: true}

  ch7a:
    n_trials: 10
    trial_epochs: 10      # null: the full ch7a.train.epochs
    objective: val_action_mse   # comparable across BeT bin counts (val_loss is not)
    space:                # per pipeline, studied on every task: BeT's bins, as in chapter 5
      BeT:
        head.n_bins: {type: int, low: 8, high: 48, step: 8}
      ModifiedBeT:
        head.n_bins: {type: int, low: 8, high: 48, step: 8}

ch4:
  data:
    seed: 1000            # base seed of data generation; shard seeds derive from it
    expert_episodes: 500  # per randomisation (partial, full), split over the shards
    random_episodes: 500  # Ornstein-Uhlenbeck trajectories, per randomisation
    shards: 20            # HDF5 files (parallel jobs) per randomisation and kind
    max_steps: 200
  train:
    batch_size: 64
    lr: 1.0e-3
    latent_dim: 32
    kl_weight: 1.0
    hidden: [256, 256]
    epochs:
      random_vae: 20      # stage 1 (random_expert variants only)
      expert_vae: 20      # stage 2
      joint: 40           # stage 3: encoder + BC head on L_BC
    threads: 4
  eval:
    adaptive: {round_scenes: 50, max_rounds: 1, alpha: 0.05}  # rounds (reap.core.rounds); max_rounds 1: the fixed design
    episodes: 50          # rollouts per trained model (thesis: 50)
    episode_seed: 12345   # the same evaluation episodes for every variant
    max_steps: 200
  figure:                 # Fig 4.5: this agent beside the expert, first evaluation episode
    variant: random_expert-partial-gray
    seed: 0
  probe:                  # fig_4_pretraining: whether pre-training on random trajectories helps (README)
    seed: 0
    variants: [expert_only-partial-gray, expert_only-full-gray, random_expert-partial-gray, random_expert-full-gray]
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
      train: {epochs: {joint: 40}}   # at this data size the shared count is kept (the 3x of config.yaml is not measured here)
    expert_only-full-depth:
      approach: expert_only
      randomisation: full
      observation: depth
      train: {epochs: {joint: 40}}
    random_expert-partial-depth:
      approach: random_expert
      randomisation: partial
      observation: depth
      train: {epochs: {joint: 40}}
    random_expert-full-depth:
      approach: random_expert
      randomisation: full
      observation: depth
      train: {epochs: {joint: 40}}

# Chapter 5: the eight architectures of Table 5.1 on the simulated xArm6 and its mock-ups.
ch5:
  data:
    seed: 2000            # base seed of the demonstrations; shard seeds derive from it
    mockups: [1, 2, 3, 4] # training mock-ups; mock-up 5 is held out
    shards: 40             # HDF5 files (parallel jobs)
    episodes_per_shard: 10  # recorded demonstrations per shard (thesis: 400 in all)
    offsets_per_demo: null   # sub-sampled 3 Hz trajectories kept per demonstration (null: all 10-13, as the thesis)
  resnet18_weights: null  # local torchvision ResNet18 weights for VanillaBeT; null: random, frozen
  train:
    batch_size: 64
    lr: 1.0e-3
    epochs: 50
    threads: 1
    val_action_windows: 256   # validation windows scored by val_action_mse
  eval:
    adaptive: {round_scenes: 50, max_rounds: 1, alpha: 0.05}  # rounds (reap.core.rounds); max_rounds 1: the fixed design
    trials: 50            # per model and seed, cycling mock-ups 1-5 (thesis: 50)
    eval_seed: 5150       # the same trials for every model
    max_seconds: 30       # success within this time (thesis: 30 s)
    num_inference_steps: null  # Diffusion Policy denoising steps per plan (null: as trained)
    embedding_trials: 1   # trials whose embeddings Fig 5.9 shows
  figure:                 # Fig 5.7 agent; Fig 5.9 compares embeddings with and without VQ
    variant: ConvVQDense
    seed: 0
    vq_variant: ConvVQDense
    plain_variant: ConvDense
  # Diffusion Policy as the thesis and diffusion_policy train it: epsilon prediction, the U-Net at
  # reap's full width (64-128-256); the smaller profiles predict the clean chunk (config.yaml).
  variants:               # encoder x bottleneck x head (parameters: reap.ch5.models.builder)
    VanillaBeT: {encoder: resnet18_frozen, bottleneck: none, head: bet, train: {epochs: 50}}
    ConvBeT: {encoder: conv_residual, bottleneck: none, head: bet, train: {epochs: 50}}
    ConvVQBeT: {encoder: conv_residual, bottleneck: vq, head: bet, train: {epochs: 50}}
    ConvDP: {encoder: conv_residual, bottleneck: none, head: {type: diffusion, prediction_type: epsilon, down_dims: [64, 128, 256]}, train: {epochs: 50}}
    ConvVQDP: {encoder: conv_residual, bottleneck: vq, head: {type: diffusion, prediction_type: epsilon, down_dims: [64, 128, 256]}, train: {epochs: 50}}
    ConvDense: {encoder: conv_residual, bottleneck: none, head: dense}
    ConvVEDense: {encoder: conv_residual, bottleneck: variational, head: dense}
    ConvVQDense: {encoder: conv_residual, bottleneck: vq, head: dense}
  scaling:                # success vs demonstrations: snakemake results/ch5/fig_5_scaling.png (not in all)
    variants: [ConvDense, ConvVQDense]
    demonstrations: [10, 25, 50, 100, 200, 400]   # trained on the first N of the study's own demonstrations
    shards: 40
    episodes_per_shard: 10

# Chapter 6: one-shot visual servoing on the simulated gantry with a soft gripper (Table 6.2).
ch6:
  data:
    seed: 3000            # the conical spirals (spiral i derives from this and i)
    spirals: 17            # trajectories (thesis: 17)
    pairs_per_spiral: 981  # (image, z, target) pairs per spiral (thesis: ~981)
    depth_mm: 0           # start this far below the grasp pose (thesis: 0, at it); reap.ch6.spiral
    shards: 17             # HDF5 files (parallel jobs)
    demo_seed: 3001       # the one expert demonstration whose manipulation is replayed
    detection_seed: 3002  # rendered, automatically labelled images for yolo-vs's detector
    detection_images: 200  # (thesis: ~200)
  train:                  # vq-rec, vq-norec and cnn-c2f (yolo-vs: its own detector defaults)
    batch_size: 64
    lr: 1.0e-3
    epochs: 20
    threads: 1
    max_train_windows: null  # windows per epoch (null: all)
  eval:
    adaptive: {round_scenes: 50, max_rounds: 1, alpha: 0.05}  # rounds (reap.core.rounds); max_rounds 1: the fixed design
    trials: 50            # per model and seed, clusters of 2-5 (thesis: 50)
    eval_seed: 6160       # the same trials for every approach
    max_servo_seconds: 30  # servoing gives up after this long
  figure:                 # Fig 6.9: this approach beside the expert
    approach: vq-rec
    seed: 0
  baselines: [straight-down, cluster-centre]  # image-free rows of Table 6.2 (reap.ch6.predictors)
  envelope:               # fig_6_envelope: replayed-grasp success vs the servo end point (reap.ch6.envelope)
    dxy_mm: [0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20]        # horizontal offsets from the grasp point
    dz_mm: [-12, -10, -8, -6, -4, -3, -2, -1, 0, 1, 2, 3, 4, 5, 6, 8]   # height offsets, + too high
    trials: 12              # clusters per cell (2-5 mushrooms in turn)
    seed: 6170
  approaches:             # the rows of Table 6.2 (sizes: reap.ch6.models.builder; thesis at paper)
    vq-rec:
      model: {decoder: {hidden: [1024, 1024]}, vq: {codebook_size: 1024}}
    vq-norec:
      model: {decoder: {hidden: [1024, 1024]}, vq: {codebook_size: 1024}}
    cnn-c2f:
      model: {cnn: {channels: [32, 64, 64, 64], hidden: [256]}}
    yolo-vs:
      train: {epochs: 60}

# Chapter 7a: robomimic Lift, Can and Square in robosuite (Table 7.1, Figs 7.6-7.9):
#   snakemake --cores all ch7a
ch7a:
  tasks: [lift, can, square]
  data:
    source: auto          # download (robomimic's ph datasets), generate (scripted, offline), auto: download if reachable,
                          # decided once per task and kept in <cache_dir>/<task>/auto_source.json (delete it to decide again)
    cache_dir: data/robomimic  # downloads kept here, outside results/
    seed: 7000            # scripted demonstrations and the train/valid split
    demos: 200            # per task (thesis, robomimic ph: 200)
    image_size: 84        # agentview and eye-in-hand, square (thesis: 84)
    valid_fraction: 0.1   # robomimic's mask/valid
  train:                  # every pipeline (thesis: robomimic's BeT / diffusion_policy recipes)
    epochs: 100
    batch_size: 32
    lr: 1.0e-4
    weight_decay: 1.0e-6
    grad_clip: 1.0
    threads: 1
    val_action_windows: 256   # validation windows scored by val_action_mse
  eval:                   # rollouts from initial states shared by every pipeline and seed of a task
    adaptive: {round_scenes: 50, max_rounds: 1, alpha: 0.05}  # rounds (reap.core.rounds); max_rounds 1: the fixed design
    episodes: 50          # per task, pipeline and seed (thesis: 50)
    episode_seed: 7100    # the same initial states for every pipeline
    horizon: 400          # steps within which the task's success check must hold (robomimic: 400)
    num_inference_steps: null  # Diffusion Policy denoising steps per plan (null: as trained, 100)
  figure:                 # Figs 7.6-7.9: a RepL pipeline's first evaluation episode
    pipeline: ModifiedDP
    seed: 0
    sequence_task: square # Fig 7.9: one slot across an episode of this task
    slot: 1               # 0-based: the thesis shows the second slot
    frames: 8
    top_k: 3              # highest-scoring patches drawn per slot
  pipelines:              # the rows of Table 7.1: encoder x head (reap.ch7a.models.policy)
    BeT: {encoder: {type: resnet18, norm: batch}, head: {type: bet, window: 2}}
    ModifiedBeT: {encoder: {type: repl, layers: 4, slots: 4}, head: {type: bet, window: 2}}
    DP: {encoder: {type: resnet18, norm: group}, head: {type: diffusion, obs_horizon: 2, pred_horizon: 16, action_steps: 8, prediction_type: epsilon}, train: {epochs: 100}}
    ModifiedDP: {encoder: {type: repl, layers: 4, slots: 4, resnet_norm: group}, head: {type: diffusion, obs_horizon: 2, pred_horizon: 16, action_steps: 8, prediction_type: epsilon}, train: {epochs: 100}}

# Chapter 7b: goal-conditioned mushroom picking in chapter 5's xArm scene (Tables 7.2, 7.3).
ch7b:
  data:                   # the chapter-5 expert picking the target, tracked pixel on every frame
    seed: 7200
    demos: 200            # recorded demonstrations (thesis: 200)
    shards: 8
    offsets_per_demo: null   # sub-sampled 3 Hz trajectories kept per demonstration (null: all 10-13)
  scene:                  # reap.ch7b.scene.GoalSceneConfig
    mockups: 3            # in view, the target included
    target_square: 0.04   # m, where the target stands around the scene centre
    neighbour_distance: [0.075, 0.10]   # m from the target
    min_spacing: 0.075    # m between stems
  tracker:                # reap.ch7b.data.TrackerConfig; OpenCV's Boosting tracker
    box_size: 14          # px, about a cap in the first frame
    min_similarity: 0.3   # patch NCC with the last frame below which the track counts as lost
    click_std: 1.0        # px, how far from the cap's centre the target is given
    rate_hz: 30           # camera frames the tracker sees per second (the policy acts at 3 Hz)
  goal:                   # how the pixel is given (reap.ch7b.goal): cross arm and distance-map breadth
    alpha: 0.1            # eq. 7.9, per pixel
    cross: 3              # px
  train:
    epochs: 100
    batch_size: 32
    lr: 1.0e-4
    weight_decay: 1.0e-6
    grad_clip: 1.0
    threads: 1
    valid_fraction: 0.1   # of the recorded demonstrations, held out whole
    val_action_windows: 256
  eval:                   # shared seeded scenes for every pipeline, mode and seed
    adaptive: {round_scenes: 40, max_rounds: 1, alpha: 0.05}  # rounds (reap.core.rounds); max_rounds 1: the fixed design
    trials: 40             # per pipeline, mode and seed (thesis: 40 in simulation)
    episode_seed: 7300
    max_seconds: 30.0      # a trial without a pick is "missed" (thesis: 30 s, as chapter 5)
    num_inference_steps: null  # DDIM steps per plan (null: as trained, 100)
  figure:                 # Figs 7.10-7.11: a RepL pipeline's slots on evaluation trial 0, drawn vs coords
    pipeline: ModifiedDP
    seed: 0
    slot: 0               # Fig 7.11's slot (0-based)
    frames: 6
    top_k: 3              # highest-scoring patches drawn per slot
  pipelines:              # Tables 7.2/7.3 rows; modes: the goal modes each is trained with
    DPWithoutFrames: {encoder: {type: resnet18, norm: group, width: 64}, frames: blank, modes: [drawn, coords], head: {type: diffusion, obs_horizon: 2, pred_horizon: 16, action_steps: 8, prediction_type: epsilon, down_dims: [64, 128, 256]}}
    DP: {encoder: {type: resnet18, norm: group, width: 64}, modes: [map, drawn, coords], head: {type: diffusion, obs_horizon: 2, pred_horizon: 16, action_steps: 8, prediction_type: epsilon, down_dims: [64, 128, 256]}}
    ModifiedDP: {encoder: {type: repl, layers: 4, slots: 3, resnet_norm: group, resnet_width: 64}, modes: [map, drawn, coords], head: {type: diffusion, obs_horizon: 2, pred_horizon: 16, action_steps: 8, prediction_type: epsilon, down_dims: [64, 128, 256]}}

bundle:                   # deployment bundles: results/bundles/<chapter>/<variant>/seed<k>/ (README)
  enabled: false          # true: `snakemake --cores all` builds and verifies them too (`snakemake bundles` always does)
  policies:               # <chapter>/<variant>/seed<k>: seed 0, never a seed picked by its score
    - ch4/random_expert-full-gray/seed0   # Random + Expert, grayscale, full randomisation
    - ch5/ConvVQDense/seed0
    - ch6/vq-rec/seed0
  parity_episodes: 1      # evaluation trials recorded for the parity check
  parity_seconds: 10.0    # seconds recorded of each
  closed_loop_trials: null   # the bundle driven in simulation: null, every trial of the policy's evaluation
