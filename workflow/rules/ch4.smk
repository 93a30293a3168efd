# Chapter 4: behavioural cloning in simulation (Table 4.2, Fig 4.5). Code: src/reap/ch4.
# Paths and parameters: the chapter's section of rules/common.smk.


localrules:
    ch4,
    ch4_eval,
    ch4_table,
    ch4_figure,
    ch4_pretraining_figure,


# ---------------------------------------------------------------- data ----------------


# Chapter 4 data: scripted-expert and Ornstein-Uhlenbeck trajectories, one HDF5 shard per job.


rule ch4_generate:
    output:
        f"{RESULTS}/ch4/data/{{randomisation}}/{{kind}}/shard{{shard}}.hdf5",
    log:
        f"{LOGS}/ch4_generate/{{randomisation}}-{{kind}}-shard{{shard}}.log",
    benchmark:
        f"{BENCH}/ch4_generate/{{randomisation}}-{{kind}}-shard{{shard}}.tsv"
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=2000,
    params:
        episodes=lambda wc: ch4_shard_episodes(config, wc.kind, int(wc.shard)),
        seed=lambda wc: ch4_shard_seed(config, wc.randomisation, wc.kind, int(wc.shard)),
        max_steps=CH4["data"]["max_steps"],
    shell:
        "reap ch4-generate --kind {wildcards.kind} --randomisation {wildcards.randomisation}"
        " --episodes {params.episodes} --seed {params.seed} --max-steps {params.max_steps}"
        " --out {output} > {log} 2>&1"


# ---------------------------------------------------------------- hyperparameter search ----
# One Optuna study per variant; its best parameters feed training. A changed search
# space (or objective) is a new study and a new tuned.yaml, so tuning and everything
# after it rerun, and nothing else.


rule ch4_tune:
    input:
        random=ch4_train_data("random"),
        expert=ch4_train_data("expert"),
        workers=tune_worker_files("ch4/{variant}"),
    output:
        tuned=f"{RESULTS}/ch4/{{variant}}/tuned.yaml",
        summary=f"{RESULTS}/ch4/{{variant}}/tune/summary.json",
        history=f"{RESULTS}/ch4/{{variant}}/tune/history.png",
    log:
        f"{LOGS}/ch4_tune/{{variant}}.log",
    benchmark:
        f"{BENCH}/ch4_tune/{{variant}}.tsv"
    conda:
        REAP_ENV
    threads: CH4["train"]["threads"]
    resources:
        **MODEL_JOB,
        mem_mb=4000,
    params:
        spec=ch4_tune_spec_json,
        space=CH4_TUNE_SPACE_JSON,
        settings=CH4_TUNE_SETTINGS_JSON,
        role=tune_study_role,
    shell:
        "reap ch4-tune --variant {wildcards.variant} --spec {params.spec:q}"
        " --space {params.space:q} --tune {params.settings:q}"
        " --random-data {input.random} --expert-data {input.expert}"
        " {params.role} > {log} 2>&1"


# One of tune.workers jobs running trials of the study above at once (on different nodes
# under SLURM); the study's own job then only records what they found.
use rule ch4_tune as ch4_tune_worker with:
    input:
        random=ch4_train_data("random"),
        expert=ch4_train_data("expert"),
    output:
        f"{RESULTS}/ch4/{{variant}}/tune/worker{{worker}}.json",
    log:
        f"{LOGS}/ch4_tune/{{variant}}-worker{{worker}}.log",
    benchmark:
        f"{BENCH}/ch4_tune/{{variant}}-worker{{worker}}.tsv"
    params:
        role=tune_worker_role,


# ---------------------------------------------------------------- training ------------


# Chapter 4 training: VAE + MLP behavioural cloning, three stages, one job per variant and seed.


rule ch4_train:
    input:
        random=ch4_train_data("random"),
        expert=ch4_train_data("expert"),
        tuned=tuned_input("ch4", "variant", CH4_TUNED),
    output:
        model=f"{RESULTS}/ch4/{{variant}}/seed{{seed}}/model.pt",
        metrics=f"{RESULTS}/ch4/{{variant}}/seed{{seed}}/train_metrics.json",
    log:
        f"{LOGS}/ch4_train/{{variant}}-seed{{seed}}.log",
    benchmark:
        f"{BENCH}/ch4_train/{{variant}}-seed{{seed}}.tsv"
    conda:
        REAP_ENV
    threads: CH4["train"]["threads"]
    resources:
        **MODEL_JOB,
        mem_mb=4000,
    params:
        spec=ch4_spec_json,
        out_dir=lambda wc, output: os.path.dirname(output.model),
        tuned=tuned_flag,
    shell:
        "reap ch4-train --variant {wildcards.variant} --spec {params.spec:q}"
        " --random-data {input.random} --expert-data {input.expert}"
        " --seed {wildcards.seed} --out-dir {params.out_dir} {params.tuned} > {log} 2>&1"


# ---------------------------------------------------------------- evaluation ----------


# Chapter 4 evaluation: rollouts on the fixed evaluation episodes shared by every variant, in
# rounds (rules/rounds.smk); round 0 also records episode 0's trace (Fig 4.5).


rule ch4_evaluate:
    input:
        model=f"{RESULTS}/ch4/{{variant}}/seed{{seed}}/model.pt",
    output:
        round=f"{RESULTS}/ch4/{{variant}}/seed{{seed}}/rounds/round0.json",
        trace=f"{RESULTS}/ch4/{{variant}}/seed{{seed}}/trace.npz",
    log:
        f"{LOGS}/ch4_evaluate/{{variant}}-seed{{seed}}-round0.log",
    benchmark:
        f"{BENCH}/ch4_evaluate/{{variant}}-seed{{seed}}-round0.tsv"
    conda:
        REAP_ENV
    threads: 1
    resources:
        **MODEL_JOB,
        mem_mb=2000,
    params:
        randomisation=ch4_randomisation,
        episodes=ROUND_PLANS["ch4"].round_scenes,
        episode_seed=CH4["eval"]["episode_seed"],
        max_steps=CH4["eval"]["max_steps"],
        rounds=round_args("ch4"),
        side=side_outputs("trace"),
    shell:
        "reap ch4-evaluate --variant {wildcards.variant} --model {input.model}"
        " --randomisation {params.randomisation} --episodes {params.episodes}"
        " --episode-seed {params.episode_seed} --max-steps {params.max_steps}"
        " --seed {wildcards.seed} {params.rounds} --out {output.round} {params.side} > {log} 2>&1"


use rule ch4_evaluate as ch4_evaluate_round with:
    output:
        round=f"{RESULTS}/ch4/{{variant}}/seed{{seed}}/rounds/round{{round}}.json",
    log:
        f"{LOGS}/ch4_evaluate/{{variant}}-seed{{seed}}-round{{round}}.log",
    benchmark:
        f"{BENCH}/ch4_evaluate/{{variant}}-seed{{seed}}-round{{round}}.tsv"
    wildcard_constraints:
        round=r"[1-9]\d*",


rule ch4_eval:
    input:
        merged_rounds("ch4", lambda wc: wc.variant),
    output:
        f"{RESULTS}/ch4/{{variant}}/seed{{seed}}/eval.json",
    log:
        f"{LOGS}/ch4_eval/{{variant}}-seed{{seed}}.log",
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=500,
    shell:
        "reap merge-rounds --chapter ch4 --rounds {input} --out {output} > {log} 2>&1"


rule ch4_expert_trace:
    output:
        f"{RESULTS}/ch4/expert_trace/{{randomisation}}.npz",
    log:
        f"{LOGS}/ch4_expert_trace/{{randomisation}}.log",
    benchmark:
        f"{BENCH}/ch4_expert_trace/{{randomisation}}.tsv"
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=1000,
    params:
        episode_seed=CH4["eval"]["episode_seed"],
        max_steps=CH4["eval"]["max_steps"],
    shell:
        "reap ch4-expert-trace --randomisation {wildcards.randomisation}"
        " --episode-seed {params.episode_seed} --max-steps {params.max_steps}"
        " --out {output} > {log} 2>&1"


# ---------------------------------------------------------------- pre-training probe ----
# Whether random-trajectory pre-training helps (finding 1): the run's stages 1-2 trained again
# without the joint stage, then a linear probe of both models' latents, their reconstruction,
# and the random trajectories' coverage of the expert's states (reap.ch4.probe).


rule ch4_probe:
    input:
        model=f"{RESULTS}/ch4/{{variant}}/seed{{seed}}/model.pt",
        metrics=f"{RESULTS}/ch4/{{variant}}/seed{{seed}}/train_metrics.json",
        random=ch4_probe_random_data,
        expert=ch4_train_data("expert"),
    output:
        f"{RESULTS}/ch4/{{variant}}/seed{{seed}}/probe.json",
    log:
        f"{LOGS}/ch4_probe/{{variant}}-seed{{seed}}.log",
    benchmark:
        f"{BENCH}/ch4_probe/{{variant}}-seed{{seed}}.tsv"
    conda:
        REAP_ENV
    threads: CH4["train"]["threads"]
    resources:
        **MODEL_JOB,
        mem_mb=5000,  # the training's, and the expert frames (uint8) it probes beside them
    shell:
        "reap ch4-probe --model {input.model} --metrics {input.metrics}"
        " --random-data {input.random} --expert-data {input.expert} --out {output} > {log} 2>&1"


# ---------------------------------------------------------------- tables and figures ----
# Plotting is kept apart from computing, so restyling a figure or a table reruns no
# training or evaluation.


rule ch4_table:
    input:
        CH4_EVALS,
    output:
        csv=reported(CH4_TABLES[0], 4),
        md=CH4_TABLES[1],
    log:
        f"{LOGS}/ch4_table/table_4_2.log",
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=500,
    shell:
        "reap ch4-table --evals {input} --out-csv {output.csv} --out-md {output.md} > {log} 2>&1"


rule ch4_figure:
    input:
        agent=f"{RESULTS}/ch4/{CH4_FIGURE_VARIANT}/seed{CH4_FIGURE_SEED}/trace.npz",
        expert=f"{RESULTS}/ch4/expert_trace/{CH4_FIGURE_RANDOMISATION}.npz",
    output:
        png=reported(CH4_FIGURES[0], 4),
        pdf=CH4_FIGURES[1],
    log:
        f"{LOGS}/ch4_figure/fig_4_5.log",
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=500,
    shell:
        "reap ch4-figure --agent {input.agent} --expert {input.expert}"
        " --out-png {output.png} --out-pdf {output.pdf} > {log} 2>&1"


rule ch4_pretraining_figure:
    input:
        probes=CH4_PROBES,
        evals=CH4_PROBE_EVALS,
    output:
        png=reported(CH4_PRETRAINING_FIGURE[0], 4),
        pdf=CH4_PRETRAINING_FIGURE[1],
    log:
        f"{LOGS}/ch4_pretraining_figure/fig_4_pretraining.log",
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=500,
    shell:
        "reap ch4-pretraining-figure --probes {input.probes} --evals {input.evals}"
        " --out-png {output.png} --out-pdf {output.pdf} > {log} 2>&1"


# `snakemake ch4`: the chapter's tables and figures (its findings are in results/findings.md, `snakemake decide`).
rule ch4:
    input:
        CH4_TABLES,
        CH4_FIGURES,
        CH4_PRETRAINING_FIGURE,
