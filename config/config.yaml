# Default profile: every table and figure of chapters 4-7 on a laptop CPU. What it costs,
# per chapter and stage, is what a run's benchmark files say (`reap plan`; the run README
# quotes is archived in docs/runs/). Same keys as config/smoke.yaml and config/paper.yaml;
# only sizes differ. Every key: config/README.md.
#   snakemake --cores all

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
  ch5:
    n_trials: 3
    trial_epochs: 1       # null: the full ch5.train.epochs
    objective: val_action_mse   # comparable across BeT bin counts (val_loss is not)
    space:                # the thesis tuned approach-specific settings, such as BeT's bins
      VanillaBeT:
        head.n_bins: {type: int, low: 8, high: 48, step: 8}
      ConvBeT:
        head.n_bins: {type: int, low: 8, high: 48, step: 8}
      ConvVQBeT:
        head.n_bins: {type: int, low: 8, high: 48, step: 8}
  ch6:
    n_trials: 3
    trial_epochs: 3       # null: the approach's own epochs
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
    n_trials: 3
    trial_epochs: 1       # null: the full ch7a.train.epochs
    objective: val_action_mse   # comparable across BeT bin counts (val_loss is not)
    space:                # per pipeline, studied on every task: BeT's bins, as in chapter 5
      BeT:
        head.n_bins: {type: int, low: 8, high: 48, step: 8}
      ModifiedBeT:
        head.n_bins: {type: int, low: 8, high: 48, step: 8}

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
    adaptive: {round_scenes: 20, max_rounds: 5, alpha: 0.05}  # 2 rounds for every model, 3 more while finding 1 is open (reap.core.rounds)
    episodes: 40          # rollouts per trained model (thesis: 50); finding 1 needed 32 at 30 (README)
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
    # The depth variants train the joint stage three times longer.  At 8 epochs a depth
    # agent's held-out BC loss is still 1.3 (gray: 0.27) and it misses the cap by 10-26 mm
    # (0 of 8 validation episodes); at 24 it is 0.35 and 4 of 8 succeed.  The noisy depth
    # image does determine the offset (a small CNN regresses it to 0.7 mm, gray 0.4 mm): the
    # VAE-BC model is slower to learn it, not blind.  Gray stays at 8: at 24 its held-out
    # loss falls further but its rollouts hesitate to close (5 of 8 against 8 of 8).
    expert_only-partial-depth:
      approach: expert_only
      randomisation: partial
      observation: depth
      train: {epochs: {joint: 24}}   # see the note above the depth variants
    expert_only-full-depth:
      approach: expert_only
      randomisation: full
      observation: depth
      train: {epochs: {joint: 24}}   # see the note above the depth variants
    random_expert-partial-depth:
      approach: random_expert
      randomisation: partial
      observation: depth
      train: {epochs: {joint: 24}}   # see the note above the depth variants
    random_expert-full-depth:
      approach: random_expert
      randomisation: full
      observation: depth
      train: {epochs: {joint: 24}}   # see the note above the depth variants

# Chapter 5: the eight architectures of Table 5.1 on the simulated xArm6 and its mock-ups.
ch5:
  data:
    seed: 2000            # base seed of the demonstrations; shard seeds derive from it
    mockups: [1, 2, 3, 4] # training mock-ups; mock-up 5 is held out
    shards: 2             # HDF5 files (parallel jobs)
    episodes_per_shard: 20  # recorded demonstrations per shard (thesis: 400 in all)
    offsets_per_demo: 3   # sub-sampled 3 Hz trajectories kept per demonstration (null: all 10-13, as the thesis)
  resnet18_weights: null  # local torchvision ResNet18 weights for VanillaBeT; null: random, frozen
  train:
    batch_size: 64
    lr: 1.0e-3
    epochs: 15            # Dense variants; BeT and DP entries set their own (below)
    threads: 1
    val_action_windows: 64   # validation windows scored by val_action_mse
  eval:
    adaptive: {round_scenes: 20, max_rounds: 1, alpha: 0.05}  # rounds (reap.core.rounds); max_rounds 1: the fixed design
    trials: 20            # per model and seed, cycling mock-ups 1-5 (thesis: 50)
    eval_seed: 5150       # the same trials for every model
    max_seconds: 30       # success within this time (thesis: 30 s)
    num_inference_steps: 16  # Diffusion Policy denoising steps per plan (null: as trained)
    embedding_trials: 1   # trials whose embeddings Fig 5.9 shows
  figure:                 # Fig 5.7 agent; Fig 5.9 compares embeddings with and without VQ
    variant: ConvVQDense
    seed: 0
    vq_variant: ConvVQDense
    plain_variant: ConvDense
  # encoder x bottleneck x head (parameters: reap.ch5.models.builder).  Training time per row
  # is about equal, not epochs: an optimiser step of Dense is cheaper than BeT's (3 frames a
  # window) and DP's (2 frames, a U-Net), so Dense trains more epochs; Table 5.1 states each
  # row's epochs and steps (step costs: docs/notebook/2026-12-18-ch5-table-5-1.md).
  # Diffusion Policy (docs/chapters/ch5.md): the denoiser predicts the clean chunk
  # (prediction_type: sample), not the noise as the thesis and diffusion_policy do, and its
  # U-Net is half diffusion_policy's small width; both measured on this data in
  # docs/notebook/2026-12-18-ch5-diffusion-target.md.
  variants:
    VanillaBeT: {encoder: resnet18_frozen, bottleneck: none, head: bet, train: {epochs: 4}}
    ConvBeT: {encoder: conv_residual, bottleneck: none, head: bet, train: {epochs: 4}}
    ConvVQBeT: {encoder: conv_residual, bottleneck: vq, head: bet, train: {epochs: 4}}
    ConvDP: {encoder: conv_residual, bottleneck: none, head: {type: diffusion, prediction_type: sample, down_dims: [32, 64, 128]}, train: {epochs: 6}}
    ConvVQDP: {encoder: conv_residual, bottleneck: vq, head: {type: diffusion, prediction_type: sample, down_dims: [32, 64, 128]}, train: {epochs: 6}}
    ConvDense: {encoder: conv_residual, bottleneck: none, head: dense}
    ConvVEDense: {encoder: conv_residual, bottleneck: variational, head: dense}
    ConvVQDense: {encoder: conv_residual, bottleneck: vq, head: dense}
  scaling:                # success vs demonstrations: snakemake results/ch5/fig_5_scaling.png (not in all)
    variants: [ConvDense, ConvVQDense]
    demonstrations: [10, 20, 40]   # trained on the first N of the study's own demonstrations
    shards: 2
    episodes_per_shard: 20

# Chapter 6: one-shot visual servoing on the simulated gantry with a soft gripper (Table 6.2).
ch6:
  data:
    seed: 3000            # the conical spirals (spiral i derives from this and i)
    spirals: 24            # trajectories (thesis: 17)
    pairs_per_spiral: 75  # (image, z, target) pairs per spiral (thesis: ~981)
    depth_mm: 0           # start this far below the grasp pose (thesis: 0, at it); reap.ch6.spiral
    shards: 4             # HDF5 files (parallel jobs)
    demo_seed: 3001       # the one expert demonstration whose manipulation is replayed
    detection_seed: 3002  # rendered, automatically labelled images for yolo-vs's detector
    detection_images: 200  # (thesis: ~200)
  train:                  # vq-rec, vq-norec and cnn-c2f (yolo-vs: its own detector defaults)
    batch_size: 32
    lr: 1.0e-3
    # ~1,300 optimiser steps: at 6 epochs of 1,000 windows (~190 steps) the models' height
    # was still the labels' mean (README, "Chapter 6: why the learned servoing failed")
    epochs: 30
    threads: 1
    max_train_windows: null  # windows per epoch (null: all)
  eval:
    adaptive: {round_scenes: 15, max_rounds: 6, alpha: 0.05}  # 2 rounds for every model, 4 more while a finding 4 is open
    # per model and seed, clusters of 2-5 (thesis: 50); the paired test over scenes needs
    # >= 6 scenes where two rows differ, which 10 scenes rarely give
    trials: 30
    eval_seed: 6160       # the same trials for every approach
    max_servo_seconds: 15  # servoing gives up after this long
  figure:                 # Fig 6.9: this approach beside the expert
    approach: vq-rec
    seed: 0
  baselines: [straight-down, cluster-centre]  # image-free rows of Table 6.2 (reap.ch6.predictors)
  envelope:               # fig_6_envelope: replayed-grasp success vs the servo end point (reap.ch6.envelope)
    dxy_mm: [0, 4, 8, 12, 16, 20]        # horizontal offsets from the grasp point
    dz_mm: [-12, -8, -6, -4, -2, 0, 2, 4, 6, 8]   # height offsets, + too high
    trials: 4              # clusters per cell (2-5 mushrooms in turn)
    seed: 6170
  approaches:             # the rows of Table 6.2 (sizes: reap.ch6.models.builder; thesis at paper)
    vq-rec:
      model: {decoder: {hidden: [128]}, vq: {codebook_size: 256}}
    vq-norec:
      model: {decoder: {hidden: [128]}, vq: {codebook_size: 256}}
    cnn-c2f:
      model: {cnn: {channels: [32, 64, 64, 64], hidden: [256]}}
    yolo-vs:
      train: {epochs: 40}

# Chapter 7a: robomimic Lift, Can and Square in robosuite (Table 7.1, Figs 7.6-7.9):
#   snakemake --cores all ch7a
ch7a:
  # Lift only at this size: on a 2-core CPU one pipeline epoch on 20 Lift demonstrations takes
  # ~30-60 CPU-s and a rollout step ~0.1 s, so all three tasks would take many hours (README).
  tasks: [lift]           # paper: [lift, can, square]
  data:
    source: auto          # download (robomimic's ph datasets), generate (scripted, offline), auto: download if reachable,
                          # decided once per task and kept in <cache_dir>/<task>/auto_source.json (delete it to decide again)
    cache_dir: data/robomimic  # downloads kept here, outside results/
    seed: 7000            # scripted demonstrations and the train/valid split
    demos: 20             # per task (thesis, robomimic ph: 200)
    image_size: 32        # agentview and eye-in-hand, square (thesis: 84)
    valid_fraction: 0.1   # robomimic's mask/valid
  train:                  # every pipeline (thesis: robomimic's BeT / diffusion_policy recipes)
    epochs: 6             # BeT and ModifiedBeT; the DP pipelines set their own (below)
    batch_size: 32
    # 1e-3, not the recipes' 1e-4: this profile takes a few hundred optimiser steps, not the
    # recipes' tens of thousands (measured: docs/notebook/2026-12-16-ch7a-default-profile-costs.md).
    lr: 1.0e-3
    weight_decay: 1.0e-6
    grad_clip: 1.0
    threads: 1
    val_action_windows: 64   # validation windows scored by val_action_mse
  eval:                   # rollouts from initial states shared by every pipeline and seed of a task
    adaptive: {round_scenes: 5, max_rounds: 3, alpha: 0.05}  # 1 round for every model, 2 more while a finding 5 is open
    episodes: 5           # per task, pipeline and seed (thesis: 50)
    episode_seed: 7100    # the same initial states for every pipeline
    horizon: 400          # steps within which the task's success check must hold (robomimic: 400)
    num_inference_steps: 16  # Diffusion Policy denoising steps per plan (null: as trained, 100)
  figure:                 # Figs 7.6-7.9: a RepL pipeline's first evaluation episode
    pipeline: ModifiedDP
    seed: 0
    sequence_task: lift   # Fig 7.9: one slot across an episode of this task (thesis: square)
    slot: 1               # 0-based: the thesis shows the second slot
    frames: 8
    top_k: 3              # highest-scoring patches drawn per slot
  pipelines:              # the rows of Table 7.1: encoder x head (reap.ch7a.models.policy)
    BeT: {encoder: {type: resnet18, norm: batch}, head: {type: bet, window: 2}}
    ModifiedBeT: {encoder: {type: repl, layers: 4, slots: 4}, head: {type: bet, window: 2}}
    # The DP pipelines train twice as long and predict the clean chunk (prediction_type: sample).
    # DP's ResNet18 uses BatchNorm here, as BeT's does: diffusion_policy's GroupNorm is there for
    # the EMA of its weights, which this training does not keep, and from scratch at a few
    # hundred steps GroupNorm learns slowly.  Both measured on Lift:
    # docs/notebook/2026-12-24-ch7a-clean-chunk-batchnorm-table-7-1.md.  The paper profile keeps
    # diffusion_policy's GroupNorm.
    DP: {encoder: {type: resnet18, norm: batch}, head: {type: diffusion, obs_horizon: 2, pred_horizon: 16, action_steps: 8, prediction_type: sample}, train: {epochs: 12}}
    ModifiedDP: {encoder: {type: repl, layers: 4, slots: 4, resnet_norm: group}, head: {type: diffusion, obs_horizon: 2, pred_horizon: 16, action_steps: 8, prediction_type: sample}, train: {epochs: 12}}

# Chapter 7b: goal-conditioned mushroom picking in chapter 5's xArm scene (Tables 7.2, 7.3).
ch7b:
  data:                   # the chapter-5 expert picking the target, tracked pixel on every frame
    seed: 7200
    demos: 40             # recorded demonstrations (thesis: 200); 20 left DP imprecise (README)
    shards: 4
    offsets_per_demo: 3   # sub-sampled 3 Hz trajectories kept per demonstration (null: all 10-13)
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
  train:                  # ~1,480 optimiser steps a run, where DP with the pixel drawn picks (README)
    epochs: 4
    batch_size: 16        # twice the updates of 32 for the same compute (paper: 32)
    lr: 1.0e-3
    weight_decay: 1.0e-6
    grad_clip: 1.0
    threads: 1
    valid_fraction: 0.1   # of the recorded demonstrations, held out whole
    val_action_windows: 32
  eval:                   # shared seeded scenes for every pipeline, mode and seed
    adaptive: {round_scenes: 10, max_rounds: 1, alpha: 0.05}  # rounds (reap.core.rounds); max_rounds 1: the fixed design
    trials: 10            # per pipeline, mode and seed (thesis: 40); a verdict needs >= 6 differing scenes
    episode_seed: 7300
    max_seconds: 30.0      # a trial without a pick is "missed" (thesis: 30 s, as chapter 5)
    num_inference_steps: 16  # DDIM steps per plan (null: as trained, 100)
  figure:                 # Figs 7.10-7.11: a RepL pipeline's slots on evaluation trial 0, drawn vs coords
    pipeline: ModifiedDP
    seed: 0
    slot: 0               # Fig 7.11's slot (0-based)
    frames: 6
    top_k: 3              # highest-scoring patches drawn per slot
  # Tables 7.2/7.3 rows; modes: the goal modes each is trained with.  ResNet18 at width 16 (a
  # quarter of torchvision's channels, in DP's encoder and in RepL's FiLM condition alike) and
  # a 32-64-128 U-Net: cheaper steps and a lower held-out error at equal steps on this data
  # (docs/notebook/2026-12-23-ch7b-tables-7-2-7-3-and-size.md); the paper profile keeps both full.
  # Where ModifiedDP's slots look, and the recipes tried for it (deep patch features, 4-32
  # slots, the learning rate, the FiLM condition's width): docs/notebook/2026-12-24-ch7b-modifieddp-slots.md.
  pipelines:
    DPWithoutFrames: {encoder: {type: resnet18, norm: group, width: 16}, frames: blank, modes: [drawn, coords], head: {type: diffusion, obs_horizon: 2, pred_horizon: 16, action_steps: 8, prediction_type: sample, down_dims: [32, 64, 128]}}
    DP: {encoder: {type: resnet18, norm: group, width: 16}, modes: [map, drawn, coords], head: {type: diffusion, obs_horizon: 2, pred_horizon: 16, action_steps: 8, prediction_type: sample, down_dims: [32, 64, 128]}}
    ModifiedDP: {encoder: {type: repl, layers: 4, slots: 3, resnet_norm: group, resnet_width: 16}, modes: [map, drawn, coords], head: {type: diffusion, obs_horizon: 2, pred_horizon: 16, action_steps: 8, prediction_type: sample, down_dims: [32, 64, 128]}}

bundle:                   # deployment bundles: results/bundles/<chapter>/<variant>/seed<k>/ (README)
  enabled: false          # true: `snakemake --cores all` builds and verifies them too (`snakemake bundles` always does)
  policies:               # <chapter>/<variant>/seed<k>: seed 0, never a seed picked by its score
    - ch4/random_expert-full-gray/seed0   # Random + Expert, grayscale, full randomisation
    - ch5/ConvVQDense/seed0
    - ch6/vq-rec/seed0
  parity_episodes: 1      # evaluation trials recorded for the parity check
  parity_seconds: 10.0    # seconds recorded of each
  closed_loop_trials: null   # the bundle driven in simulation: null, every trial of the policy's evaluation
