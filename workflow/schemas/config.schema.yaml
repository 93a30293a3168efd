$schema: "https://json-schema.org/draft/2020-12/schema"
description: >
  Configuration of the reap pipeline. The profiles (config/smoke.yaml, config/config.yaml,
  config/paper.yaml) share every key and differ only in sizes. Unknown keys are errors.
type: object
additionalProperties: false
required: [mlflow, seeds, tune, ch4]

$defs:
  posint:
    type: integer
    minimum: 1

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
    required: [enabled, storage, seed, pruner, objective, rollout, ch4]
    properties:
      enabled: {type: boolean}
      storage:
        description: Optuna storage URL; null = sqlite:///results/optuna.db.
        type: [string, "null"]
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

  ch4:
    type: object
    additionalProperties: false
    required: [data, train, eval, figure, variants]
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

      variants:
        type: object
        minProperties: 1
        propertyNames: {$ref: "#/$defs/name"}
        additionalProperties: {$ref: "#/$defs/variant"}
