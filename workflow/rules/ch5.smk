# Chapter 5: rigid gripper and mock-ups (Table 5.1, Figs 5.7-5.9, the data-scaling study).
# Code: src/reap/ch5 (the xArm scene: src/reap/sims/xarm).
# Paths and parameters: the chapter's section of rules/common.smk.


localrules:
    ch5,
    ch5_eval,
    ch5_table,
    ch5_figures,
    ch5_scaling_figure,


# ---------------------------------------------------------------- data ----------------


# Chapter 5 data: rule-based expert demonstrations on the training mock-ups (1-4), each
# recorded at ~30 Hz and sub-sampled into several 3 Hz trajectories.


rule ch5_generate:
    output:
        f"{RESULTS}/ch5/data/shard{{shard}}.hdf5",
    log:
        f"{LOGS}/ch5_generate/shard{{shard}}.log",
    benchmark:
        f"{BENCH}/ch5_generate/shard{{shard}}.tsv"
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=2000,
    params:
        mockups=" ".join(str(m) for m in CH5["data"]["mockups"]),
        episodes=CH5["data"]["episodes_per_shard"],
        seed=lambda wc: ch5_shard_seed(config, int(wc.shard)),
        offsets=CH5["data"]["offsets_per_demo"] or 0,
    shell:
        "reap ch5-generate --mockups {params.mockups} --episodes {params.episodes}"
        " --seed {params.seed} --offsets-per-demo {params.offsets} --out {output} > {log} 2>&1"


# ---------------------------------------------------------------- hyperparameter search ----
# One Optuna study per variant; its best parameters feed training. A changed search
# space (or objective) is a new study and a new tuned.yaml, so tuning and everything
# after it rerun, and nothing else.


# Chapter 5: the variants named in tune.ch5.space (BeT's action bins, as in the thesis).


rule ch5_tune:
    input:
        data=CH5_SHARDS,
        workers=tune_worker_files("ch5/{arch}"),
    output:
        tuned=f"{RESULTS}/ch5/{{arch}}/tuned.yaml",
        summary=f"{RESULTS}/ch5/{{arch}}/tune/summary.json",
        history=f"{RESULTS}/ch5/{{arch}}/tune/history.png",
    log:
        f"{LOGS}/ch5_tune/{{arch}}.log",
    benchmark:
        f"{BENCH}/ch5_tune/{{arch}}.tsv"
    conda:
        REAP_ENV
    threads: CH5["train"]["threads"]
    resources:
        **MODEL_JOB,
        mem_mb=6000,
    params:
        spec=ch5_tune_spec_json,
        space=ch5_tune_space_json,
        settings=CH5_TUNE_SETTINGS_JSON,
        role=tune_study_role,
    shell:
        "reap ch5-tune --variant {wildcards.arch} --spec {params.spec:q}"
        " --space {params.space:q} --tune {params.settings:q} --data {input.data}"
        " {params.role} > {log} 2>&1"


# One of tune.workers jobs running trials of the study above at once (on different nodes
# under SLURM); the study's own job then only records what they found.
use rule ch5_tune as ch5_tune_worker with:
    input:
        data=CH5_SHARDS,
    output:
        f"{RESULTS}/ch5/{{arch}}/tune/worker{{worker}}.json",
    log:
        f"{LOGS}/ch5_tune/{{arch}}-worker{{worker}}.log",
    benchmark:
        f"{BENCH}/ch5_tune/{{arch}}-worker{{worker}}.tsv"
    params:
        role=tune_worker_role,


# ---------------------------------------------------------------- training ------------


# Chapter 5 training: one Table 5.1 architecture and seed per job, end to end.


rule ch5_train:
    input:
        data=CH5_SHARDS,
        tuned=tuned_input("ch5", "arch", CH5_TUNED),
    output:
        model=f"{RESULTS}/ch5/{{arch}}/seed{{seed}}/model.pt",
        metrics=f"{RESULTS}/ch5/{{arch}}/seed{{seed}}/train_metrics.json",
    log:
        f"{LOGS}/ch5_train/{{arch}}-seed{{seed}}.log",
    benchmark:
        f"{BENCH}/ch5_train/{{arch}}-seed{{seed}}.tsv"
    conda:
        REAP_ENV
    threads: CH5["train"]["threads"]
    resources:
        **MODEL_JOB,
        mem_mb=6000,
    params:
        spec=ch5_spec_json,
        out_dir=lambda wc, output: os.path.dirname(output.model),
        tuned=tuned_flag,
    shell:
        "reap ch5-train --variant {wildcards.arch} --spec {params.spec:q} --data {input.data}"
        " --seed {wildcards.seed} --out-dir {params.out_dir} {params.tuned} > {log} 2>&1"


# ---------------------------------------------------------------- evaluation ----------


# Chapter 5 evaluation: the same trials (cycling mock-ups 1-5) for every architecture, in rounds
# (rules/rounds.smk); round 0 also records trial 0's trace (Fig 5.7) and embeddings (Fig 5.9).


rule ch5_evaluate:
    input:
        model=f"{RESULTS}/ch5/{{arch}}/seed{{seed}}/model.pt",
    output:
        record=f"{RESULTS}/ch5/{{arch}}/seed{{seed}}/rounds/round0.json",
        trace=f"{RESULTS}/ch5/{{arch}}/seed{{seed}}/trace.npz",
        embeddings=f"{RESULTS}/ch5/{{arch}}/seed{{seed}}/embeddings.npz",
    log:
        f"{LOGS}/ch5_evaluate/{{arch}}-seed{{seed}}-round0.log",
    benchmark:
        f"{BENCH}/ch5_evaluate/{{arch}}-seed{{seed}}-round0.tsv"
    conda:
        REAP_ENV
    threads: 1
    resources:
        **MODEL_JOB,
        mem_mb=3000,
    params:
        trials=ROUND_PLANS["ch5"].round_scenes,
        eval_seed=CH5["eval"]["eval_seed"],
        max_seconds=CH5["eval"]["max_seconds"],
        embedding_trials=CH5["eval"]["embedding_trials"],
        inference_steps=(
            f"--num-inference-steps {CH5['eval']['num_inference_steps']}" if CH5["eval"]["num_inference_steps"] else ""
        ),
        rounds=round_args("ch5"),
        side=side_outputs("trace", "embeddings"),
    shell:
        "reap ch5-evaluate --variant {wildcards.arch} --model {input.model}"
        " --trials {params.trials} --eval-seed {params.eval_seed} --seed {wildcards.seed}"
        " --max-seconds {params.max_seconds} --embedding-trials {params.embedding_trials}"
        " {params.inference_steps} {params.rounds} --out {output.record} {params.side} > {log} 2>&1"


use rule ch5_evaluate as ch5_evaluate_round with:
    output:
        record=f"{RESULTS}/ch5/{{arch}}/seed{{seed}}/rounds/round{{round}}.json",
    log:
        f"{LOGS}/ch5_evaluate/{{arch}}-seed{{seed}}-round{{round}}.log",
    benchmark:
        f"{BENCH}/ch5_evaluate/{{arch}}-seed{{seed}}-round{{round}}.tsv"
    wildcard_constraints:
        round=r"[1-9]\d*",


rule ch5_eval:
    input:
        merged_rounds("ch5", lambda wc: wc.arch),
    output:
        f"{RESULTS}/ch5/{{arch}}/seed{{seed}}/eval.json",
    log:
        f"{LOGS}/ch5_eval/{{arch}}-seed{{seed}}.log",
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=500,
    shell:
        "reap merge-rounds --chapter ch5 --rounds {input} --out {output} > {log} 2>&1"


rule ch5_expert_trace:
    output:
        trace=CH5_EXPERT_TRACE,
        eval=CH5_EXPERT_EVAL,
    log:
        f"{LOGS}/ch5_expert_trace/trial0.log",
    benchmark:
        f"{BENCH}/ch5_expert_trace/trial0.tsv"
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=1000,
    params:
        trials=CH5["eval"]["trials"],
        eval_seed=CH5["eval"]["eval_seed"],
        max_seconds=CH5["eval"]["max_seconds"],
    shell:
        "reap ch5-expert-trace --eval-seed {params.eval_seed} --trials {params.trials}"
        " --max-seconds {params.max_seconds} --out {output.trace} --out-eval {output.eval} > {log} 2>&1"


# ---------------------------------------------------------------- tables and figures ----
# Plotting is kept apart from computing, so restyling a figure or a table reruns no
# training or evaluation.


rule ch5_table:
    input:
        CH5_EVALS + [CH5_EXPERT_EVAL],
    output:
        csv=reported(CH5_TABLES[0], 5),
        md=CH5_TABLES[1],
    log:
        f"{LOGS}/ch5_table/table_5_1.log",
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=500,
    shell:
        "reap ch5-table --evals {input} --out-csv {output.csv} --out-md {output.md} > {log} 2>&1"


rule ch5_figures:
    input:
        evals=CH5_EVALS,
        agent=ch5_run_file(CH5["figure"]["variant"], "trace.npz"),
        expert=CH5_EXPERT_TRACE,
        vq=ch5_run_file(CH5["figure"]["vq_variant"], "embeddings.npz"),
        plain=ch5_run_file(CH5["figure"]["plain_variant"], "embeddings.npz"),
    output:
        [reported(f, 5) if f.endswith(".png") else f for f in CH5_FIGURES],
    log:
        f"{LOGS}/ch5_figures/figures.log",
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=1000,
    params:
        out_dir=lambda wc, output: os.path.dirname(output[0]),
    shell:
        "reap ch5-figures --evals {input.evals} --agent-trace {input.agent}"
        " --expert-trace {input.expert} --embeddings-vq {input.vq}"
        " --embeddings-plain {input.plain} --out-dir {params.out_dir} > {log} 2>&1"


# ---------------------------------------------------------------- the data-scaling study ----


# Chapter 5 data scaling: success against the number of demonstrations, for the variants
# in ch5.scaling.variants, three seeds each (results/ch5/fig_5_scaling.png; its own
# target, not part of `all`). The same commands as Table 5.1's jobs, on the study's own
# demonstrations; each model trains on the first N of them.


use rule ch5_generate as ch5_scaling_generate with:
    output:
        f"{RESULTS}/ch5/scaling/data/shard{{shard}}.hdf5",
    log:
        f"{LOGS}/ch5_scaling_generate/shard{{shard}}.log",
    benchmark:
        f"{BENCH}/ch5_scaling_generate/shard{{shard}}.tsv"
    params:
        mockups=" ".join(str(m) for m in CH5["data"]["mockups"]),
        episodes=SCALING["episodes_per_shard"],
        seed=lambda wc: ch5_shard_seed(config, int(wc.shard), study="scaling"),
        offsets=CH5["data"]["offsets_per_demo"] or 0,


use rule ch5_train as ch5_scaling_train with:
    input:
        data=CH5_SCALING_SHARDS,
    output:
        model=f"{RESULTS}/ch5/scaling/{{arch}}/n{{demos}}/seed{{seed}}/model.pt",
        metrics=f"{RESULTS}/ch5/scaling/{{arch}}/n{{demos}}/seed{{seed}}/train_metrics.json",
    log:
        f"{LOGS}/ch5_scaling_train/{{arch}}-n{{demos}}-seed{{seed}}.log",
    benchmark:
        f"{BENCH}/ch5_scaling_train/{{arch}}-n{{demos}}-seed{{seed}}.tsv"
    params:
        spec=ch5_scaling_spec_json,
        out_dir=lambda wc, output: os.path.dirname(output.model),
        tuned="",


# The scaling study's models on all of Table 5.1's fixed trials, in one job (no findings read them).
use rule ch5_evaluate as ch5_scaling_evaluate with:
    input:
        model=f"{RESULTS}/ch5/scaling/{{arch}}/n{{demos}}/seed{{seed}}/model.pt",
    output:
        record=f"{RESULTS}/ch5/scaling/{{arch}}/n{{demos}}/seed{{seed}}/eval.json",
        trace=f"{RESULTS}/ch5/scaling/{{arch}}/n{{demos}}/seed{{seed}}/trace.npz",
        embeddings=f"{RESULTS}/ch5/scaling/{{arch}}/n{{demos}}/seed{{seed}}/embeddings.npz",
    log:
        f"{LOGS}/ch5_scaling_evaluate/{{arch}}-n{{demos}}-seed{{seed}}.log",
    benchmark:
        f"{BENCH}/ch5_scaling_evaluate/{{arch}}-n{{demos}}-seed{{seed}}.tsv"
    params:
        trials=CH5["eval"]["trials"],
        eval_seed=CH5["eval"]["eval_seed"],
        max_seconds=CH5["eval"]["max_seconds"],
        embedding_trials=CH5["eval"]["embedding_trials"],
        inference_steps=(
            f"--num-inference-steps {CH5['eval']['num_inference_steps']}" if CH5["eval"]["num_inference_steps"] else ""
        ),
        rounds="",
        side=side_outputs("trace", "embeddings"),


rule ch5_scaling_figure:
    input:
        CH5_SCALING_EVALS,
    output:
        png=reported(CH5_SCALING_OUTPUTS[0], 5),
        pdf=CH5_SCALING_OUTPUTS[1],
        csv=CH5_SCALING_OUTPUTS[2],
    log:
        f"{LOGS}/ch5_scaling_figure/figure.log",
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=500,
    shell:
        "reap ch5-scaling-figure --evals {input} --out-png {output.png} --out-pdf {output.pdf}"
        " --out-csv {output.csv} > {log} 2>&1"


# `snakemake ch5`: the chapter's tables and figures (its findings are in results/findings.md, `snakemake decide`).
rule ch5:
    input:
        CH5_TABLES,
        CH5_FIGURES,
