$schema: "https://json-schema.org/draft/2020-12/schema"
description: >
  Configuration of the reap pipeline. The profiles (config/smoke.yaml, config/config.yaml,
  config/paper.yaml) share every key and differ only in sizes. Unknown keys are errors.
type: object
additionalProperties: false
required: [mlflow, device, cluster, seeds, tune, ch4, ch5, ch6, ch7a, ch7b, bundle]

$defs:
  posint:
    type: integer
    minimum: 1

  adaptive:
    description: >
      Evaluation in rounds until the chapter's findings are decided (reap.core.rounds): rounds
      of round_scenes scenes; every model runs the chapter's scenes (a whole number of rounds),
      then one more round at a time while a finding that involves it is open, up to
      max_rounds; each finding is read by a confidence sequence at level alpha, valid whatever
      round it stops at. Absent or null: one round of the chapter's scenes, read by the
      fixed-n tests.
    type: [object, "null"]
    additionalProperties: false
    required: [round_scenes, max_rounds, alpha]
    properties:
      round_scenes: {$ref: "#/$defs/posint"}
      max_rounds: {$ref: "#/$defs/posint"}
      alpha: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 0.5}

  slot_features:
    description: >
      What RepL's eq. 7.8 averages per slot: the initial patch embeddings z_0 or the
      FiLM-conditioned ConvMixer output z_L (reap.core.nn.repl).
    enum: [initial, deep]

  resnet_width:
    description: >
      Channels of ResNet18's first stage (64, torchvision's; the stages have 1, 2, 4, 8 times
      it). A multiple of 16, GroupNorm's group size (reap.core.nn.resnet).
    type: integer
    minimum: 16
    multipleOf: 16

  name:
    type: string
    pattern: "^[A-Za-z0-9][A-Za-z0-9_.+-]*$"

  epochs:
    type: object
    additionalProperties: false
    description: Epochs of each training stage; random_vae is skipped for expert_only variants.
    properties:
      random_vae: {type: integer, minimum: 0}
      expert_vae: {type: integer, minimum: 0}
      joint: {type: integer, minimum: 1}

  train:
    type: object
    additionalProperties: false
    properties:
      batch_size: {$ref: "#/$defs/posint"}
      lr: {type: number, exclusiveMinimum: 0}
      latent_dim: {$ref: "#/$defs/posint"}
      kl_weight: {type: number, minimum: 0}
      hidden:
        description: Hidden layer widths of the behavioural-cloning MLP.
        type: array
        minItems: 1
        items: {$ref: "#/$defs/posint"}
      epochs: {$ref: "#/$defs/epochs"}
      threads:
        description: torch threads (and Snakemake threads) of one training job.
        $ref: "#/$defs/posint"

  distribution:
    description: One searched parameter of an Optuna study.
    type: object
    required: [type]
    oneOf:
      - additionalProperties: false
        required: [type, low, high]
        properties:
          type: {const: float}
          low: {type: number}
          high: {type: number}
          log: {type: boolean}
          step: {type: [number, "null"], exclusiveMinimum: 0}
      - additionalProperties: false
        required: [type, low, high]
        properties:
          type: {const: int}
          low: {type: integer}
          high: {type: integer}
          log: {type: boolean}
          step: {$ref: "#/$defs/posint"}
      - additionalProperties: false
        required: [type, choices]
        properties:
          type: {const: categorical}
          choices: {type: array, minItems: 1}

  search_space:
    description: >
      Dotted keys of a variant's training spec (a key without a dot means train.<key>)
      mapped to their distributions.
    type: object
    minProperties: 1
    propertyNames: {pattern: "^[A-Za-z_][A-Za-z0-9_.]*$"}
    additionalProperties: {$ref: "#/$defs/distribution"}

  variant:
    type: object
    additionalProperties: false
    required: [approach, randomisation, observation]
    properties:
      approach:
        description: expert_only skips the VAE pre-training on random trajectories.
        enum: [expert_only, random_expert]
      randomisation: {enum: [partial, full]}
      observation: {enum: [gray, depth]}
      train:
        description: Per-variant overrides of ch4.train (deep-merged).
        $ref: "#/$defs/train"

  ch5_part:
    description: >
      One part of a chapter-5 architecture: its type alone, or the type with parameters
      (see reap.ch5.models.builder for every parameter and its default).
    oneOf:
      - type: string
      - type: object
        required: [type]
        properties:
          type: {type: string}

  ch7a_train:
    type: object
    additionalProperties: false
    properties:
      epochs: {$ref: "#/$defs/posint"}
      batch_size: {$ref: "#/$defs/posint"}
      lr: {type: number, exclusiveMinimum: 0}
      weight_decay: {type: number, minimum: 0}
      grad_clip: {type: number, exclusiveMinimum: 0}
      threads: {$ref: "#/$defs/posint"}
      val_action_windows:
        description: Validation windows whose executed actions val_action_mse scores (the tuning objective).
        $ref: "#/$defs/posint"
  ch7b_train:
    type: object
    additionalProperties: false
    properties:
      epochs: {$ref: "#/$defs/posint"}
      batch_size: {$ref: "#/$defs/posint"}
      lr: {type: number, exclusiveMinimum: 0}
      weight_decay: {type: number, minimum: 0}
      grad_clip: {type: number, exclusiveMinimum: 0}
      threads: {$ref: "#/$defs/posint"}
      valid_fraction: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}
      val_action_windows: {$ref: "#/$defs/posint"}
  ch5_train:
    type: object
    additionalProperties: false
    properties:
      batch_size: {$ref: "#/$defs/posint"}
      lr: {type: number, exclusiveMinimum: 0}
      weight_decay: {type: number, minimum: 0}
      epochs: {type: integer, minimum: 0}
      threads:
        description: torch threads (and Snakemake threads) of one training job.
        $ref: "#/$defs/posint"
      val_fraction: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}
      device:
        description: >
          Not a setting: the top-level device says where models run. Kept here only so that
          the config check can say so (reap.ch5.config.semantic_errors).
      val_action_windows:
        description: >
          Validation windows whose executed action is scored (val_action_mse); Diffusion
          Policy runs its whole reverse process on each.
        type: integer
        minimum: 0
      grad_clip: {type: [number, "null"], exclusiveMinimum: 0}
      lr_schedule:
        description: Learning rate per optimiser step, cosine (lr down to 0 over the run) or constant.
        enum: [cosine, constant]
      demonstrations:
        description: >
          Train and validate on the first N recorded demonstrations only (null: all); the
          data-scaling study sets it.
        oneOf:
          - {type: "null"}
          - {type: integer, minimum: 2}
      checkpoint:
        description: >
          Weights kept in model.pt: best (the epoch of lowest val_action_mse) or last.
        enum: [best, last]
      augment:
        description: >
          Training-image augmentation (never at validation or rollout): a random shift of
          up to shift pixels (edge padding), brightness and contrast factors drawn from
          1 +- brightness / contrast. Zeros switch it off.
        type: object
        additionalProperties: false
        properties:
          shift: {type: integer, minimum: 0}
          brightness: {type: number, minimum: 0, maximum: 1}
          contrast: {type: number, minimum: 0, maximum: 1}

  ch5_variant:
    description: One row of Table 5.1, composed from an encoder, a bottleneck and a head.
    type: object
    additionalProperties: false
    required: [encoder, bottleneck, head]
    properties:
      proprio:
        description: >
          Proprioceptive inputs concatenated to the image embedding before the head
          (z, yaw, grip; default all three, [] = image only).
        type: array
        uniqueItems: true
        items: {enum: [z, yaw, grip]}
      encoder:
        description: conv_residual | resnet18_frozen (or an object with type and parameters).
        $ref: "#/$defs/ch5_part"
      bottleneck:
        description: none | vq | variational (or an object with type and parameters).
        $ref: "#/$defs/ch5_part"
      head:
        description: dense | bet | diffusion (or an object with type and parameters).
        $ref: "#/$defs/ch5_part"
      train:
        description: Per-variant overrides of ch5.train.
        $ref: "#/$defs/ch5_train"

  ch6_train:
    type: object
    additionalProperties: false
    properties:
      batch_size: {$ref: "#/$defs/posint"}
      lr: {type: number, exclusiveMinimum: 0}
      weight_decay: {type: number, minimum: 0}
      epochs: {type: integer, minimum: 0}
      threads:
        description: torch threads (and Snakemake threads) of one training job.
        $ref: "#/$defs/posint"
      val_fraction: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}
      grad_clip: {type: [number, "null"], exclusiveMinimum: 0}
      max_train_windows:
        description: Training windows per epoch (an evenly spread subset); null = all.
        oneOf:
          - {type: "null"}
          - $ref: "#/$defs/posint"

  ch6_approach:
    description: >
      Overrides of one Table 6.2 approach (checked by reap.ch6.models and
      reap.ch6.spec before any job runs).
    type: object
    additionalProperties: false
    properties:
      model:
        description: "Architecture overrides, e.g. {decoder: {hidden: [256]}, vq: {codebook_size: 256}}."
        type: object
      loss:
        description: "beta (VQ commitment weight) and lambda_rec (reconstruction weight, vq-rec only)."
        type: object
        additionalProperties: false
        properties:
          beta: {type: number, minimum: 0}
          lambda_rec: {type: [number, "null"], minimum: 0}
      train:
        description: Overrides of ch6.train (yolo-vs has its own detector defaults instead).
        $ref: "#/$defs/ch6_train"
      augment:
        description: Brightness, contrast and Gaussian-noise augmentation (and reverse_prob / hflip).
        type: object

properties:
  mlflow:
    type: object
    additionalProperties: false
    required: [tracking_uri]
    properties:
      tracking_uri:
        description: >
          null = sqlite:///results/mlflow.db. The environment variable
          MLFLOW_TRACKING_URI, when set, overrides this.
        type: [string, "null"]

  device:
    description: >
      Where models train, tune and evaluate: cpu (exact determinism), cuda (a GPU; on
      SLURM the training, tuning and evaluation jobs then request one) or auto (cuda when
      torch sees one, else cpu). Simulation always runs on the CPU.
    enum: [auto, cpu, cuda]

  cluster:
    description: >
      Where SLURM jobs go (profiles/slurm); ignored by a local run. null leaves
      the choice to SLURM's defaults.
    type: object
    additionalProperties: false
    required: [partition, account, gpu_partition]
    properties:
      partition: {type: [string, "null"], pattern: "^[A-Za-z0-9_.,-]+$"}
      account: {type: [string, "null"], pattern: "^[A-Za-z0-9_.-]+$"}
      gpu_partition:
        description: Partition of the GPU jobs when device is cuda (null = partition).
        type: [string, "null"]
        pattern: "^[A-Za-z0-9_.,-]+$"

  seeds:
    description: Training seeds; every variant is trained and evaluated once per seed.
    type: array
    minItems: 1
    uniqueItems: true
    items: {type: integer, minimum: 0}

  tune:
    description: >
      Optuna search, one study per (chapter, variant). With enabled false the DAG has no
      tune jobs and training uses the config's own values.
    type: object
    additionalProperties: false
    required: [enabled, storage, workers, batch, seed, pruner, objective, rollout, ch4, ch5, ch6, ch7a]
    properties:
      enabled: {type: boolean}
      storage:
        description: >
          Optuna storage URL, sqlite:///<file> or postgresql://... (also postgres:// or
          postgresql+<driver>://), the schemes whose proposal lock reap.core.tune.storage
          knows; null = sqlite:///results/optuna.db. Handed to the tune jobs as
          REAP_TUNE_STORAGE, not as a param: moving it reruns nothing, and its password
          stays out of the printed commands and Snakemake's records.
        type: [string, "null"]
        pattern: "^(sqlite:///|postgres(ql)?(\\+[A-Za-z0-9_]+)?://)"
        writeOnly: true  # may hold a password: errors name the key, not the value
      workers:
        description: >
          Tune jobs per study running its trials at once (on different nodes under
          SLURM; the storage must then be a shared postgresql:// URL). 1: the study's own
          job runs every trial.
        $ref: "#/$defs/posint"
      batch:
        description: >
          Trials proposed together (a generation), each from the finished generations
          before it. The trials found do not depend on tune.workers, only on this: 1 is
          the sequential study; set it to tune.workers for parallel speed.
        $ref: "#/$defs/posint"
      seed:
        description: Seed of the TPE sampler (and of the trial trainings).
        type: integer
        minimum: 0
      pruner: {enum: [median, hyperband, none]}
      objective:
        description: >
          val_loss = held-out BC loss (offline); rollout = success rate on simulated
          validation episodes (never the evaluation episodes).
        enum: [val_loss, rollout]
      rollout:
        type: object
        additionalProperties: false
        required: [episodes, episode_seed, max_steps]
        properties:
          episodes: {$ref: "#/$defs/posint"}
          episode_seed: {type: integer, minimum: 0}
          max_steps: {$ref: "#/$defs/posint"}
      ch4:
        type: object
        additionalProperties: false
        required: [n_trials, trial_epochs, space]
        properties:
          n_trials:
            description: Complete or pruned trials per study (a rerun only adds the missing ones).
            $ref: "#/$defs/posint"
          trial_epochs:
            description: Shorter training per trial (reduced-fidelity search); null = as ch4.train.
            oneOf:
              - {type: "null"}
              - $ref: "#/$defs/epochs"
          space: {$ref: "#/$defs/search_space"}
      ch5:
        type: object
        additionalProperties: false
        required: [n_trials, trial_epochs, objective, space]
        properties:
          n_trials: {$ref: "#/$defs/posint"}
          trial_epochs:
            description: Epochs of each trial's training; null = ch5.train.epochs.
            oneOf:
              - {type: "null"}
              - {type: integer, minimum: 1}
          objective:
            description: >
              val_action_mse = held-out error of the executed action (comparable across bin
              counts; the default); val_loss; rollout = success on validation trials
              (tune.rollout.episodes trials of tune.rollout.episode_seed).
            enum: [val_action_mse, val_loss, rollout]
          space:
            description: >
              Variants that get a study, each with its search space (keys such as
              head.n_bins, bottleneck.beta, train.lr). Variants not named train untuned.
            type: object
            propertyNames: {$ref: "#/$defs/name"}
            additionalProperties: {$ref: "#/$defs/search_space"}

      ch7a:
        description: One study per (task, pipeline) named in space, on the task's observation file.
        type: object
        additionalProperties: false
        required: [n_trials, trial_epochs, objective, space]
        properties:
          n_trials: {$ref: "#/$defs/posint"}
          trial_epochs:
            description: Epochs of each trial's training; null = ch7a.train.epochs.
            oneOf:
              - {type: "null"}
              - {type: integer, minimum: 1}
          objective:
            description: >
              val_action_mse = held-out error of the executed actions (comparable across bin
              counts); val_loss = the head's held-out loss.
            enum: [val_action_mse, val_loss]
          space:
            description: Pipelines that get a study, each with its search space (e.g. head.n_bins).
            type: object
            propertyNames: {$ref: "#/$defs/name"}
            additionalProperties: {$ref: "#/$defs/search_space"}
      ch6:
        type: object
        additionalProperties: false
        required: [n_trials, trial_epochs, space]
        properties:
          n_trials: {$ref: "#/$defs/posint"}
          trial_epochs:
            description: Epochs of each trial's training; null = the approach's own epochs.
            oneOf:
              - {type: "null"}
              - {type: integer, minimum: 1}
          space:
            description: >
              The spiral-trained approaches that get a study (objective: validation target-position
              error, mm), each with its search space (train.lr, loss.beta, loss.lambda_rec, ...).
            type: object
            propertyNames: {enum: [vq-rec, vq-norec, cnn-c2f]}
            additionalProperties: {$ref: "#/$defs/search_space"}

  ch4:
    type: object
    additionalProperties: false
    required: [data, train, eval, figure, probe, variants]
    properties:
      data:
        type: object
        additionalProperties: false
        required: [seed, expert_episodes, random_episodes, shards, max_steps]
        properties:
          seed:
            description: Base seed of data generation (shard seeds derive from it).
            type: integer
            minimum: 0
          expert_episodes:
            description: Expert episodes per randomisation (split over the shards).
            $ref: "#/$defs/posint"
          random_episodes:
            description: Ornstein-Uhlenbeck episodes per randomisation (split over the shards).
            $ref: "#/$defs/posint"
          shards:
            description: Files (and parallel jobs) per randomisation and kind.
            $ref: "#/$defs/posint"
          max_steps: {$ref: "#/$defs/posint"}

      train:
        allOf:
          - $ref: "#/$defs/train"
          - required: [batch_size, lr, latent_dim, kl_weight, hidden, epochs, threads]
            properties:
              epochs:
                required: [random_vae, expert_vae, joint]

      eval:
        type: object
        additionalProperties: false
        required: [episodes, episode_seed, max_steps]
        properties:
          adaptive: {$ref: "#/$defs/adaptive"}
          episodes:
            description: Rollouts per trained model (the thesis used 50).
            $ref: "#/$defs/posint"
          episode_seed:
            description: Base seed of the evaluation episodes, the same for every variant.
            type: integer
            minimum: 0
          max_steps: {$ref: "#/$defs/posint"}

      figure:
        description: Which trained agent Fig 4.5 shows beside the expert.
        type: object
        additionalProperties: false
        required: [variant, seed]
        properties:
          variant: {$ref: "#/$defs/name"}
          seed: {type: integer, minimum: 0}

      probe:
        description: >
          The pre-training probe (results/ch4/<variant>/seed<k>/probe.json and
          results/ch4/fig_4_pretraining.png): what the VAE's latent holds before and after the
          joint stage, its reconstruction error, the joint stage's BC loss and whether the random
          trajectories cover the expert's states, for one training seed of each variant named.
        type: object
        additionalProperties: false
        required: [seed, variants]
        properties:
          seed:
            description: The training seed whose models are probed (one of seeds).
            type: integer
            minimum: 0
          variants:
            description: Keys of ch4.variants to probe; the figure shows them side by side.
            type: array
            minItems: 1
            uniqueItems: true
            items: {$ref: "#/$defs/name"}

      variants:
        type: object
        minProperties: 1
        propertyNames: {$ref: "#/$defs/name"}
        additionalProperties: {$ref: "#/$defs/variant"}

  ch5:
    type: object
    additionalProperties: false
    required: [data, resnet18_weights, train, eval, figure, variants, scaling]
    properties:
      scaling:
        description: >
          The data-scaling study (results/ch5/fig_5_scaling.png, its own target, not in
          `all`): success against the number of demonstrations, trained on the first N of
          its own demonstrations, three seeds each, evaluated on the Table 5.1 trials.
        type: object
        additionalProperties: false
        required: [variants, demonstrations, shards, episodes_per_shard]
        properties:
          variants:
            type: array
            minItems: 1
            uniqueItems: true
            items: {$ref: "#/$defs/name"}
          demonstrations:
            type: array
            minItems: 1
            uniqueItems: true
            items: {type: integer, minimum: 2}
          shards: {$ref: "#/$defs/posint"}
          episodes_per_shard: {$ref: "#/$defs/posint"}
      data:
        type: object
        additionalProperties: false
        required: [seed, mockups, shards, episodes_per_shard, offsets_per_demo]
        properties:
          offsets_per_demo:
            description: >
              Sub-sampled 3 Hz trajectories kept per demonstration, at evenly spread
              offsets (null keeps all 10-13, as the thesis did); they are near-duplicates.
            oneOf:
              - {type: "null"}
              - $ref: "#/$defs/posint"
          seed:
            description: Base seed of the demonstrations (shard seeds derive from it).
            type: integer
            minimum: 0
          mockups:
            description: Training mock-ups (mock-up 5 is held out for evaluation only).
            type: array
            minItems: 1
            uniqueItems: true
            items: {enum: [1, 2, 3, 4]}
          shards:
            description: Files (and parallel jobs) of demonstrations.
            $ref: "#/$defs/posint"
          episodes_per_shard:
            description: >
              Recorded demonstrations per shard (400 in all in the thesis), each sub-sampled
              into several 3 Hz trajectories.
            $ref: "#/$defs/posint"
      resnet18_weights:
        description: >
          Local torchvision ResNet18 state_dict for the frozen encoder of VanillaBeT (it
          cannot be downloaded here); null = random frozen weights, stated in the run's
          tags and the table's footnote.
        type: [string, "null"]
      train:
        allOf:
          - $ref: "#/$defs/ch5_train"
          - required: [batch_size, lr, epochs, threads, val_action_windows]
      eval:
        type: object
        additionalProperties: false
        required: [trials, eval_seed, max_seconds, num_inference_steps, embedding_trials]
        properties:
          adaptive: {$ref: "#/$defs/adaptive"}
          trials:
            description: Trials per model and seed, cycling mock-ups 1-5 (the thesis used 50).
            $ref: "#/$defs/posint"
          eval_seed:
            description: Seed of the shared evaluation trials, the same for every model.
            type: integer
            minimum: 0
          max_seconds:
            description: Success must come within this many simulated seconds (the thesis used 30).
            type: number
            exclusiveMinimum: 0
          num_inference_steps:
            description: Diffusion Policy denoising steps per plan at rollout; null = as trained.
            oneOf:
              - {type: "null"}
              - $ref: "#/$defs/posint"
          embedding_trials:
            description: Trials whose embeddings are kept for Fig 5.9.
            $ref: "#/$defs/posint"
      figure:
        description: >
          Fig 5.7 shows this variant beside the expert; Fig 5.9 compares vq_variant's
          embeddings with plain_variant's, all from this seed.
        type: object
        additionalProperties: false
        required: [variant, seed, vq_variant, plain_variant]
        properties:
          variant: {$ref: "#/$defs/name"}
          seed: {type: integer, minimum: 0}
          vq_variant: {$ref: "#/$defs/name"}
          plain_variant: {$ref: "#/$defs/name"}
      variants:
        type: object
        minProperties: 1
        propertyNames: {$ref: "#/$defs/name"}
        additionalProperties: {$ref: "#/$defs/ch5_variant"}

  ch6:
    type: object
    additionalProperties: false
    required: [data, train, eval, figure, approaches, baselines, envelope]
    properties:
      data:
        type: object
        additionalProperties: false
        required: [seed, spirals, pairs_per_spiral, depth_mm, shards, demo_seed, detection_seed, detection_images]
        properties:
          seed:
            description: Seed of the conical spirals (spiral i of every shard derives from it and i).
            type: integer
            minimum: 0
          spirals:
            description: Conical-spiral trajectories (the thesis used 17).
            $ref: "#/$defs/posint"
          pairs_per_spiral:
            description: (image, z, target) pairs recorded per spiral (about 981 in the thesis).
            $ref: "#/$defs/posint"
          depth_mm:
            description: >-
              How far below the grasp pose each spiral starts, mm (the thesis starts at the grasp
              pose, 0), so that the data holds views just below it with labels that point up.
            type: number
            minimum: 0
            maximum: 8
          shards:
            description: Files (and parallel jobs) the spirals are split over.
            $ref: "#/$defs/posint"
          demo_seed:
            description: Seed of the one expert demonstration whose manipulation is replayed.
            type: integer
            minimum: 0
          detection_seed:
            description: Seed of the rendered, automatically labelled detector images.
            type: integer
            minimum: 0
          detection_images:
            description: Labelled images for yolo-vs's detector (about 200 in the thesis).
            $ref: "#/$defs/posint"
      train:
        description: Training of the spiral-trained approaches (vq-rec, vq-norec, cnn-c2f).
        allOf:
          - $ref: "#/$defs/ch6_train"
          - required: [batch_size, lr, epochs, threads]
      eval:
        type: object
        additionalProperties: false
        required: [trials, eval_seed, max_servo_seconds]
        properties:
          adaptive: {$ref: "#/$defs/adaptive"}
          trials:
            description: Trials per model and seed on clusters of 2-5 mushrooms (the thesis used 50).
            $ref: "#/$defs/posint"
          eval_seed:
            description: Seed of the shared evaluation trials, the same for every approach.
            type: integer
            minimum: 0
          max_servo_seconds:
            description: Servoing stops after this long even if the prediction never comes within 1 mm.
            type: number
            exclusiveMinimum: 0
      figure:
        description: >
          Fig 6.9 shows this approach's rollout beside the expert's; Figs 6.8 and 6.10 show
          every spiral-trained approach; all from this seed.
        type: object
        additionalProperties: false
        required: [approach, seed]
        properties:
          approach: {enum: [vq-rec, vq-norec, cnn-c2f, yolo-vs]}
          seed: {type: integer, minimum: 0}
      baselines:
        description: >
          Image-free rows of Table 6.2 through the same servo loop and replay: straight down
          from the start, or to the centroid of the cluster's caps (reap.ch6.predictors).
        type: array
        uniqueItems: true
        items: {enum: [straight-down, cluster-centre]}
      envelope:
        description: >
          fig_6_envelope: the replayed grasp's success vs the servo end point's offset from
          the grasp point, on a grid of horizontal (dxy) and height (dz, + too high) offsets
          (reap.ch6.envelope).  Both lists hold 0, the ideal grasp.
        type: object
        additionalProperties: false
        required: [dxy_mm, dz_mm, trials, seed]
        properties:
          dxy_mm: {type: array, minItems: 1, uniqueItems: true, items: {type: number, minimum: 0}, contains: {const: 0}}
          dz_mm: {type: array, minItems: 1, uniqueItems: true, items: {type: number}, contains: {const: 0}}
          trials: {type: integer, minimum: 1, description: clusters per grid cell (2-5 mushrooms in turn)}
          seed: {type: integer, minimum: 0}
      approaches:
        description: The rows of Table 6.2, with their overrides ({} = as the thesis).
        type: object
        additionalProperties: false
        required: [vq-rec, vq-norec, cnn-c2f, yolo-vs]
        properties:
          vq-rec: {$ref: "#/$defs/ch6_approach"}
          vq-norec: {$ref: "#/$defs/ch6_approach"}
          cnn-c2f: {$ref: "#/$defs/ch6_approach"}
          yolo-vs: {$ref: "#/$defs/ch6_approach"}

  ch7a:
    description: >
      Chapter 7a (robomimic Lift, Can, Square in robosuite): Table 7.1 and the slot
      figures, `snakemake --cores all ch7a`.
    type: object
    additionalProperties: false
    required: [tasks, data, train, eval, figure, pipelines]
    properties:
      eval:
        description: Rollouts in robosuite from seeded initial states shared by every pipeline and seed of a task.
        type: object
        additionalProperties: false
        required: [episodes, episode_seed, horizon, num_inference_steps]
        properties:
          adaptive: {$ref: "#/$defs/adaptive"}
          episodes:
            description: Rollouts per task, pipeline and seed (thesis - 50).
            $ref: "#/$defs/posint"
          episode_seed:
            description: Base seed of the shared initial states.
            type: integer
            minimum: 0
          horizon:
            description: Steps within which the task's success check must hold (robomimic - 400).
            $ref: "#/$defs/posint"
          num_inference_steps:
            description: Diffusion Policy denoising steps per plan (null - as trained, 100).
            type: [integer, "null"]
            minimum: 1
      figure:
        description: The RepL pipeline and seed whose first evaluation episode Figs 7.6-7.9 draw.
        type: object
        additionalProperties: false
        required: [pipeline, seed, sequence_task, slot, frames, top_k]
        properties:
          pipeline: {$ref: "#/$defs/name"}
          seed: {type: integer, minimum: 0}
          sequence_task:
            description: Fig 7.9's task (thesis - square).
            enum: [lift, can, square]
          slot:
            description: Fig 7.9's slot, 0-based (thesis - the second).
            type: integer
            minimum: 0
          frames:
            description: Fig 7.9's evenly spaced episode steps.
            $ref: "#/$defs/posint"
          top_k:
            description: Highest-scoring patches drawn per slot (thesis - 3).
            $ref: "#/$defs/posint"
      train:
        description: Behavioural cloning of every pipeline (AdamW, cosine schedule); a pipeline's own `train` overrides it.
        allOf:
          - $ref: "#/$defs/ch7a_train"
          - required: [epochs, batch_size, lr, weight_decay, grad_clip, threads, val_action_windows]
      pipelines:
        description: >
          The rows of Table 7.1, each an encoder (resnet18 with batch or group norm, or repl)
          and a head (bet or diffusion) with their parameters (reap.ch7a.models.policy).
        type: object
        minProperties: 1
        propertyNames: {$ref: "#/$defs/name"}
        additionalProperties:
          type: object
          additionalProperties: false
          required: [encoder, head]
          properties:
            train:
              description: This pipeline's training settings over ch7a.train (e.g. its own epochs or lr).
              $ref: "#/$defs/ch7a_train"
            encoder:
              type: object
              required: [type]
              properties:
                type: {enum: [resnet18, repl]}
                width: {$ref: "#/$defs/resnet_width"}
                resnet_width: {$ref: "#/$defs/resnet_width"}
                slot_features: {$ref: "#/$defs/slot_features"}
            head:
              type: object
              required: [type]
              properties:
                type: {enum: [bet, diffusion]}
      tasks:
        description: The robomimic tasks of Table 7.1 to build.
        type: array
        minItems: 1
        uniqueItems: true
        items: {enum: [lift, can, square]}
      data:
        type: object
        additionalProperties: false
        required: [source, cache_dir, seed, demos, image_size, valid_fraction]
        properties:
          source:
            description: >
              download: robomimic's proficient-human raw datasets (its registry's URLs),
              failing with a clear message offline; generate: scripted robosuite demonstrations
              in the same layout; auto: download where robomimic's host answers (or the
              download is cached), else generate, decided once per task and kept in
              <cache_dir>/<task>/auto_source.json, which later runs read instead of probing
              again. Every training and evaluation record names the source its data came
              from (data_source).
            enum: [auto, download, generate]
          cache_dir:
            description: Where downloads are kept, outside results/ so that removing results does not download again.
            type: string
            minLength: 1
          seed:
            description: Base seed of the scripted demonstrations and of the train/valid split.
            type: integer
            minimum: 0
          demos:
            description: Demonstrations per task, the first N of the source (thesis, robomimic ph - 200).
            $ref: "#/$defs/posint"
          image_size:
            description: Side of the square agentview and eye-in-hand images, pixels (thesis - 84).
            type: integer
            minimum: 16
            maximum: 256
          valid_fraction:
            description: Share of the demonstrations in robomimic's mask/valid filter key.
            type: number
            minimum: 0
            exclusiveMaximum: 1
          expected_sha256:
            description: Optional SHA-256 per task that a downloaded file must have (robomimic's registry lists none).
            type: object
            additionalProperties: {type: string, pattern: "^[0-9a-f]{64}$"}
  ch7b:
    description: >
      Chapter 7b (goal-conditioned mushroom picking in chapter 5's xArm scene): Tables 7.2
      and 7.3, Figs 7.5, 7.10, 7.11 and the tracker-drift figure, `snakemake --cores all ch7b`.
    type: object
    additionalProperties: false
    required: [data, scene, tracker, goal, train, eval, figure, pipelines]
    properties:
      data:
        type: object
        additionalProperties: false
        required: [seed, demos, shards, offsets_per_demo]
        properties:
          seed: {type: integer, minimum: 0}
          demos:
            description: Recorded expert demonstrations in all (thesis - 200).
            type: integer
            minimum: 2
          shards: {$ref: "#/$defs/posint"}
          offsets_per_demo:
            description: Sub-sampled 3 Hz trajectories kept per demonstration (null - all of them).
            oneOf:
              - {type: "null"}
              - $ref: "#/$defs/posint"
      scene:
        type: object
        additionalProperties: false
        required: [mockups, target_square, neighbour_distance, min_spacing]
        properties:
          mockups:
            description: Mock-ups in the scene, the target included.
            type: integer
            minimum: 2
          target_square: {type: number, exclusiveMinimum: 0}
          neighbour_distance:
            type: array
            minItems: 2
            maxItems: 2
            items: {type: number, exclusiveMinimum: 0}
          min_spacing: {type: number, exclusiveMinimum: 0}
      tracker:
        type: object
        additionalProperties: false
        required: [box_size, min_similarity, click_std, rate_hz]
        properties:
          box_size: {type: integer, minimum: 4}
          min_similarity: {type: number, minimum: -1, maximum: 1}
          click_std: {type: number, minimum: 0}
          rate_hz:
            description: Camera frames per second the tracker sees (a multiple of the 3 Hz control rate).
            $ref: "#/$defs/posint"
      goal:
        type: object
        additionalProperties: false
        required: [alpha, cross]
        properties:
          alpha:
            description: Eq. 7.9's breadth coefficient, per pixel.
            type: number
            exclusiveMinimum: 0
          cross: {$ref: "#/$defs/posint"}
      train:
        description: Behavioural cloning of every pipeline (AdamW, cosine schedule); a pipeline's own `train` overrides it.
        allOf:
          - $ref: "#/$defs/ch7b_train"
          - required: [epochs, batch_size, lr, weight_decay, grad_clip, threads, valid_fraction, val_action_windows]
      eval:
        type: object
        additionalProperties: false
        required: [trials, episode_seed, max_seconds, num_inference_steps]
        properties:
          adaptive: {$ref: "#/$defs/adaptive"}
          trials:
            description: Rollouts per pipeline, goal mode and seed, on shared scenes (thesis - 40).
            $ref: "#/$defs/posint"
          episode_seed: {type: integer, minimum: 0}
          max_seconds: {type: number, exclusiveMinimum: 0}
          num_inference_steps:
            type: [integer, "null"]
            minimum: 1
      figure:
        description: Figs 7.10-7.11 - a RepL pipeline's slots on evaluation trial 0, pixel drawn vs pixel coordinates.
        type: object
        additionalProperties: false
        required: [pipeline, seed, slot, frames, top_k]
        properties:
          pipeline: {$ref: "#/$defs/name"}
          seed: {type: integer, minimum: 0}
          slot:
            description: Fig 7.11's slot, 0-based.
            type: integer
            minimum: 0
          frames:
            description: Fig 7.11's policy steps shown.
            $ref: "#/$defs/posint"
          top_k:
            description: Highest-scoring patches drawn per slot.
            $ref: "#/$defs/posint"
      pipelines:
        description: The rows of Tables 7.2 and 7.3, each trained with the goal modes it lists.
        type: object
        minProperties: 1
        propertyNames: {$ref: "#/$defs/name"}
        additionalProperties:
          type: object
          additionalProperties: false
          required: [encoder, head, modes]
          properties:
            encoder:
              type: object
              required: [type]
              properties:
                type: {enum: [resnet18, repl]}
                width: {$ref: "#/$defs/resnet_width"}
                resnet_width: {$ref: "#/$defs/resnet_width"}
                slot_features: {$ref: "#/$defs/slot_features"}
            head:
              type: object
              required: [type]
              properties:
                type: {enum: [diffusion]}
            frames:
              description: camera, or blank (DP without frames - a black image with the target drawn in white).
              enum: [camera, blank]
            proprio:
              type: array
              items: {enum: [z, yaw, grip]}
            modes:
              type: array
              minItems: 1
              items: {enum: [map, drawn, coords]}
            train:
              $ref: "#/$defs/ch7b_train"
  bundle:
    description: >
      Deployment bundles (results/bundles/<chapter>/<variant>/seed<k>/): the network as ONNX
      and TorchScript, a manifest with the sha256 of every file, the model card and the
      runner; `snakemake --cores all bundles` builds and verifies them.
    type: object
    additionalProperties: false
    required: [enabled, policies, parity_episodes, parity_seconds, closed_loop_trials]
    properties:
      enabled:
        description: true - `rule all` builds and verifies the bundles too.
        type: boolean
      policies:
        description: The policies to bundle, <chapter>/<variant>/seed<k> (never a seed picked by its score).
        type: array
        uniqueItems: true
        items:
          type: string
          pattern: "^ch[4-7][ab]?/[A-Za-z0-9][A-Za-z0-9_.+-]*/seed[0-9]+$"
      parity_episodes:
        description: Evaluation trials whose observations are recorded for the parity check.
        $ref: "#/$defs/posint"
      parity_seconds:
        description: Seconds recorded of each.
        type: number
        exclusiveMinimum: 0
      closed_loop_trials:
        description: Trials the bundle is driven through in simulation (null - all of the policy's evaluation).
        oneOf:
          - {type: "null"}
          - $ref: "#/$defs/posint"
