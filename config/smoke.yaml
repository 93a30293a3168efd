# Smoke profile: the whole DAG (every rule, and every code path a variant selects, one seed)
# with tiny sizes, for tests and CI. Meant to finish in minutes on 2 CPU cores; its numbers
# mean nothing. Where variants share their code, it keeps fewer of them than the thesis: each
# job is a process whose imports (torch, its optimiser, MLflow's store) cost ~10 s, more than
# the smoke sizes' training, so CI's time is counted in jobs (docs/design/development.md).
#   snakemake --configfile config/smoke.yaml

mlflow:
  # null: sqlite:///results/mlflow.db (MLFLOW_TRACKING_URI, when set, wins).
  tracking_uri: null

# Where models train, tune and evaluate. cpu: the same config and seed give the same
# numbers; cuda: a GPU (on SLURM these jobs then request one); auto: cuda where torch sees one.
device: cpu

# SLURM only (profiles/slurm): partition and account of every job, and the
# partition of the GPU jobs when device is cuda. null: SLURM's defaults.
cluster:
  partition: null
  account: null
  gpu_partition: null

# Training seeds: every variant is trained and evaluated once per seed. One here: a second
# seed runs the same code again and would double CI's training jobs. The tests aggregate
# over two seeds all the same: the stand-in DAG (tests/workflow) runs this profile with
# [0, 1] through every table rule, and each chapter's table tests take several seeds. The
# other profiles train the thesis's three.
seeds: [0]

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
    episodes: 2
    episode_seed: 54321   # validation episodes: never the evaluation episodes
    max_steps: 200
  ch4:
    n_trials: 1           # one trial: the study, its storage and tuned.yaml; TPE and the pruner are unit-tested
    trial_epochs: {random_vae: 1, expert_vae: 1, joint: 1}   # null: the full ch4.train epochs
    space:
      lr: {type: float, low: 3.0e-4, high: 3.0e-3, log: true}
      latent_dim: {type: int, low: 16, high: 64, step: 16}
      kl_weight: {type: float, low: 0.1, high: 4.0, log: true}
  ch5:
    n_trials: 1
    trial_epochs: 1       # null: the full ch5.train.epochs
    objective: val_action_mse   # comparable across BeT bin counts (val_loss is not)
    space:                # the thesis tuned approach-specific settings, such as BeT's bins; one study here (default: every BeT row)
      VanillaBeT:         # the BeT row this profile keeps
        head.n_bins: {type: int, low: 8, high: 48, step: 8}
      ConvBeT: null       # config.yaml's other studies, left out: the same code as VanillaBeT's
      ConvVQBeT: null
  ch6:
    n_trials: 1
    trial_epochs: 1       # null: the approach's own epochs
    space:                # objective: validation target-position error (mm); one study here, the bundled approach's (default: every learned one)
      vq-rec:
        train.lr: {type: float, low: 3.0e-4, high: 3.0e-3, log: true}
        loss.beta: {type: float, low: 0.05, high: 1.0, log: true}
        loss.lambda_rec: {type: float, low: 0.1, high: 3.0, log: true}
      vq-norec: null      # config.yaml's other studies, left out: the same code as vq-rec's
      cnn-c2f: null

  ch7a:
    n_trials: 1
    trial_epochs: 1       # null: the full ch7a.train.epochs
    objective: val_action_mse   # comparable across BeT bin counts (val_loss is not)
    space:                # per pipeline, studied on every task: BeT's bins, as in chapter 5; one study here (default: both BeT pipelines)
      BeT:
        head.n_bins: {type: int, low: 8, high: 48, step: 8}
      ModifiedBeT: null   # config.yaml's other study, left out: the same code as BeT's

ch4:
  data:
    seed: 1000            # base seed of data generation; shard seeds derive from it
    expert_episodes: 4    # per randomisation (partial, full), split over the shards
    random_episodes: 4    # Ornstein-Uhlenbeck trajectories, per randomisation
    shards: 2             # HDF5 files (parallel jobs) per randomisation and kind
    max_steps: 200
  train:
    batch_size: 64
    lr: 1.0e-3
    latent_dim: 32
    kl_weight: 1.0
    hidden: [256, 256]
    epochs:
      random_vae: 1       # stage 1 (random_expert variants only)
      expert_vae: 1       # stage 2
      joint: 2            # stage 3: encoder + BC head on L_BC
    threads: 1
  eval:
    adaptive: {round_scenes: 2, max_rounds: 2, alpha: 0.05}  # one round, then one more while a finding is open
    episodes: 2           # rollouts per trained model (thesis: 50)
    episode_seed: 12345   # the same evaluation episodes for every variant
    max_steps: 200
  figure:                 # Fig 4.5: this agent beside the expert, first evaluation episode
    variant: random_expert-partial-gray
    seed: 0
  probe:                  # fig_4_pretraining: whether pre-training on random trajectories helps (README)
    seed: 0
    variants: [expert_only-full-gray, random_expert-full-gray]   # one pair (default: both randomisations)
  variants:               # finding 1's pair, the partial randomisation once (Fig 4.5's), one depth variant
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
    random_expert-full-depth:   # the depth input's one variant here
      approach: random_expert
      randomisation: full
      observation: depth
      train: {epochs: {joint: 6}}   # three times the gray variants' joint epochs, as in config.yaml
    # config.yaml's other variants, left out (null): the same code as those above
    expert_only-partial-gray: null   # so finding 1.partial is not_run here
    expert_only-partial-depth: null
    expert_only-full-depth: null
    random_expert-partial-depth: null

# Chapter 5: the eight architectures of Table 5.1 on the simulated xArm6 and its mock-ups.
ch5:
  data:
    seed: 2000            # base seed of the demonstrations; shard seeds derive from it
    mockups: [1, 2, 3, 4] # training mock-ups; mock-up 5 is held out
    shards: 1             # HDF5 files (parallel jobs)
    episodes_per_shard: 4  # recorded demonstrations per shard (thesis: 400 in all)
    offsets_per_demo: 2   # sub-sampled 3 Hz trajectories kept per demonstration (null: all 10-13, as the thesis)
  resnet18_weights: null  # local torchvision ResNet18 weights for VanillaBeT; null: random, frozen
  train:
    batch_size: 64
    lr: 1.0e-3
    epochs: 1
    threads: 1
    val_action_windows: 32   # validation windows scored by val_action_mse
  eval:
    adaptive: {round_scenes: 5, max_rounds: 1, alpha: 0.05}  # rounds (reap.core.rounds); max_rounds 1: the fixed design
    trials: 5            # per model and seed, cycling mock-ups 1-5 (thesis: 50)
    eval_seed: 5150       # the same trials for every model
    max_seconds: 10       # success within this time (thesis: 30 s)
    num_inference_steps: 4  # Diffusion Policy denoising steps per plan (null: as trained)
    embedding_trials: 1   # trials whose embeddings Fig 5.9 shows
  figure:                 # Fig 5.7 agent; Fig 5.9 compares embeddings with and without VQ
    variant: ConvVQDense
    seed: 0
    vq_variant: ConvVQDense
    plain_variant: ConvDense
  variants:               # encoder x bottleneck x head (parameters: reap.ch5.models.builder)
    # Every encoder, bottleneck and head once, and the rows the figures, the scaling study and
    # the bundle use; config.yaml's other rows, left out (null): compositions of the same parts
    VanillaBeT: {encoder: resnet18_frozen, bottleneck: none, head: bet, train: {epochs: 1}}
    ConvBeT: null
    ConvVQBeT: null
    ConvDP: null
    ConvVQDP: {encoder: conv_residual, bottleneck: vq, head: {type: diffusion, prediction_type: sample, down_dims: [32, 64, 128]}, train: {epochs: 1}}
    ConvDense: {encoder: conv_residual, bottleneck: none, head: dense}
    ConvVEDense: {encoder: conv_residual, bottleneck: variational, head: dense}
    ConvVQDense: {encoder: conv_residual, bottleneck: vq, head: dense}
  scaling:                # success vs demonstrations: snakemake results/ch5/fig_5_scaling.png (not in all)
    variants: [ConvDense]   # default and paper: ConvDense and ConvVQDense
    demonstrations: [2, 4]   # trained on the first N of the study's own demonstrations
    shards: 1
    episodes_per_shard: 4

# Chapter 6: one-shot visual servoing on the simulated gantry with a soft gripper (Table 6.2).
ch6:
  data:
    seed: 3000            # the conical spirals (spiral i derives from this and i)
    spirals: 4            # trajectories (thesis: 17)
    pairs_per_spiral: 30  # (image, z, target) pairs per spiral (thesis: ~981)
    depth_mm: 0           # start this far below the grasp pose (thesis: 0, at it); reap.ch6.spiral
    shards: 2             # HDF5 files (parallel jobs)
    demo_seed: 3001       # the one expert demonstration whose manipulation is replayed
    detection_seed: 3002  # rendered, automatically labelled images for yolo-vs's detector
    detection_images: 40  # (thesis: ~200)
  train:                  # vq-rec, vq-norec and cnn-c2f (yolo-vs: its own detector defaults)
    batch_size: 16
    lr: 1.0e-3
    epochs: 2
    threads: 1
    max_train_windows: null  # windows per epoch (null: all)
  eval:
    adaptive: {round_scenes: 2, max_rounds: 1, alpha: 0.05}  # rounds (reap.core.rounds); max_rounds 1: the fixed design
    trials: 2            # per model and seed, clusters of 2-5 (thesis: 50)
    eval_seed: 6160       # the same trials for every approach
    max_servo_seconds: 5  # servoing gives up after this long
  figure:                 # Fig 6.9: this approach beside the expert
    approach: vq-rec
    seed: 0
  baselines: [straight-down, cluster-centre]  # image-free rows of Table 6.2 (reap.ch6.predictors)
  envelope:               # fig_6_envelope: replayed-grasp success vs the servo end point (reap.ch6.envelope)
    dxy_mm: [0, 10]        # horizontal offsets from the grasp point
    dz_mm: [-4, 0, 4]   # height offsets, + too high
    trials: 1              # clusters per cell (2-5 mushrooms in turn)
    seed: 6170
  approaches:             # the rows of Table 6.2 (sizes: reap.ch6.models.builder; thesis at paper)
    vq-rec:
      model: {decoder: {hidden: [32]}, vq: {codebook_size: 64}}
    vq-norec:
      model: {decoder: {hidden: [32]}, vq: {codebook_size: 64}}
    cnn-c2f:
      model: {cnn: {channels: [16, 32], hidden: [64]}}
    yolo-vs:
      train: {epochs: 10}

# Chapter 7a: robomimic Lift, Can and Square in robosuite (Table 7.1, Figs 7.6-7.9):
#   snakemake --cores all ch7a
ch7a:
  tasks: [lift]           # paper: [lift, can, square]; each task's code runs in the unit tests
  data:
    source: generate      # scripted in robosuite, offline: the smoke profile never touches the network (download: tests/ch7a/test_download.py)
    cache_dir: data/robomimic  # downloads kept here, outside results/
    seed: 7000            # scripted demonstrations and the train/valid split
    demos: 2              # per task (thesis, robomimic ph: 200)
    image_size: 32        # agentview and eye-in-hand, square (thesis: 84)
    valid_fraction: 0.1   # robomimic's mask/valid
  train:                  # every pipeline (thesis: robomimic's BeT / diffusion_policy recipes)
    epochs: 1
    batch_size: 32
    lr: 1.0e-3
    weight_decay: 1.0e-6
    grad_clip: 1.0
    threads: 1
    val_action_windows: 16   # validation windows scored by val_action_mse
  eval:                   # rollouts from initial states shared by every pipeline and seed of a task
    adaptive: {round_scenes: 1, max_rounds: 1, alpha: 0.05}  # rounds (reap.core.rounds); max_rounds 1: the fixed design
    episodes: 1           # per task, pipeline and seed (thesis: 50)
    episode_seed: 7100    # the same initial states for every pipeline
    horizon: 40           # steps within which the task's success check must hold (robomimic: 400)
    num_inference_steps: 4  # Diffusion Policy denoising steps per plan (null: as trained, 100)
  figure:                 # Figs 7.6-7.9: a RepL pipeline's first evaluation episode
    pipeline: ModifiedDP
    seed: 0
    sequence_task: lift   # Fig 7.9: one slot across an episode of this task (thesis: square)
    slot: 1               # 0-based: the thesis shows the second slot
    frames: 8
    top_k: 3              # highest-scoring patches drawn per slot
  pipelines:              # the rows of Table 7.1: encoder x head (reap.ch7a.models.policy)
    # Each encoder and each head once (ModifiedDP: the figures'); config.yaml's other two rows,
    # left out (null): the same encoders and heads, crossed
    BeT: {encoder: {type: resnet18, norm: batch}, head: {type: bet, window: 2}}
    ModifiedBeT: null
    DP: null
    ModifiedDP: {encoder: {type: repl, layers: 4, slots: 4, resnet_norm: group}, head: {type: diffusion, obs_horizon: 2, pred_horizon: 16, action_steps: 8, prediction_type: sample}, train: {epochs: 1}}

# Chapter 7b: goal-conditioned mushroom picking in chapter 5's xArm scene (Tables 7.2, 7.3).
ch7b:
  data:                   # the chapter-5 expert picking the target, tracked pixel on every frame
    seed: 7200
    demos: 2            # recorded demonstrations (thesis: 200)
    shards: 1
    offsets_per_demo: 1   # sub-sampled 3 Hz trajectories kept per demonstration (null: all 10-13)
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
    epochs: 1
    batch_size: 32
    lr: 1.0e-3
    weight_decay: 1.0e-6
    grad_clip: 1.0
    threads: 1
    valid_fraction: 0.1   # of the recorded demonstrations, held out whole
    val_action_windows: 8
  eval:                   # shared seeded scenes for every pipeline, mode and seed
    adaptive: {round_scenes: 1, max_rounds: 1, alpha: 0.05}  # rounds (reap.core.rounds); max_rounds 1: the fixed design
    trials: 1             # per pipeline, mode and seed (thesis: 40 in simulation)
    episode_seed: 7300
    max_seconds: 3.0      # a trial without a pick is "missed" (thesis: 30 s, as chapter 5)
    num_inference_steps: 4  # DDIM steps per plan (null: as trained, 100)
  figure:                 # Figs 7.10-7.11: a RepL pipeline's slots on evaluation trial 0, drawn vs coords
    pipeline: ModifiedDP
    seed: 0
    slot: 0               # Fig 7.11's slot (0-based)
    frames: 6
    top_k: 3              # highest-scoring patches drawn per slot
  pipelines:              # every goal mode and both encoders once; default and paper: all of Tables 7.2 and 7.3
    DPWithoutFrames: {encoder: {type: resnet18, norm: group, width: 16}, frames: blank, modes: [drawn], head: {type: diffusion, obs_horizon: 2, pred_horizon: 16, action_steps: 8, prediction_type: sample, down_dims: [32, 64, 128]}}
    DP: {encoder: {type: resnet18, norm: group, width: 16}, modes: [map, coords], head: {type: diffusion, obs_horizon: 2, pred_horizon: 16, action_steps: 8, prediction_type: sample, down_dims: [32, 64, 128]}}
    ModifiedDP: {encoder: {type: repl, layers: 4, slots: 3, resnet_norm: group, resnet_width: 16}, modes: [drawn, coords], head: {type: diffusion, obs_horizon: 2, pred_horizon: 16, action_steps: 8, prediction_type: sample, down_dims: [32, 64, 128]}}

bundle:                   # deployment bundles: results/bundles/<chapter>/<variant>/seed<k>/ (README)
  enabled: true          # true: `snakemake --cores all` builds and verifies them too (`snakemake bundles` always does)
  policies:               # <chapter>/<variant>/seed<k>: seed 0, never a seed picked by its score
    - ch4/random_expert-full-gray/seed0   # Random + Expert, grayscale, full randomisation
    - ch5/ConvVQDense/seed0
    - ch6/vq-rec/seed0
  parity_episodes: 1      # evaluation trials recorded for the parity check
  parity_seconds: 3.0    # seconds recorded of each
  closed_loop_trials: null   # the bundle driven in simulation: null, every trial of the policy's evaluation
