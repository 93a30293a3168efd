# Chapter 7a: robomimic Lift, Can and Square in robosuite (Table 7.1, Figs 7.6-7.9).
# Code: src/reap/ch7a.  `snakemake --cores all ch7a` (or its stages: ch7a_data, ch7a_models).
# Paths: rules/common.smk.


localrules:
    ch7a_eval,
    ch7a,
    ch7a_data,
    ch7a_models,


# One task's raw robomimic file: robomimic's proficient-human dataset (downloaded once into
# ch7a.data.cache_dir) or scripted demonstrations in the same layout, as ch7a.data.source says.
rule ch7a_source:
    output:
        f"{CH7A_DATA}/{{task}}/raw.hdf5",
    log:
        f"{LOGS}/ch7a_source/{{task}}.log",
    benchmark:
        f"{BENCH}/ch7a_source/{{task}}.tsv"
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=3000,
    params:
        source=CH7A["data"]["source"],
        cache_dir=CH7A["data"]["cache_dir"],
        demos=CH7A["data"]["demos"],
        seed=CH7A["data"]["seed"],
        sha=lambda wc: (
            f"--expected-sha256 {ch7a_expected_sha256(config, wc.task)}"
            if ch7a_expected_sha256(config, wc.task)
            else ""
        ),
    shell:
        "reap ch7a-source --task {wildcards.task} --source {params.source} --cache-dir {params.cache_dir:q}"
        " --demos {params.demos} --seed {params.seed} {params.sha} --out {output} > {log} 2>&1"


# Both cameras and the proprioception of every recorded state, robomimic's train/valid keys.
rule ch7a_obs:
    input:
        f"{CH7A_DATA}/{{task}}/raw.hdf5",
    output:
        f"{CH7A_DATA}/{{task}}/obs.hdf5",
    log:
        f"{LOGS}/ch7a_obs/{{task}}.log",
    benchmark:
        f"{BENCH}/ch7a_obs/{{task}}.tsv"
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=4000,
    params:
        image_size=CH7A["data"]["image_size"],
        demos=CH7A["data"]["demos"],
        valid=CH7A["data"]["valid_fraction"],
        seed=CH7A["data"]["seed"],
    shell:
        "reap ch7a-obs --raw {input} --image-size {params.image_size} --demos {params.demos}"
        " --valid-fraction {params.valid} --seed {params.seed} --out {output} > {log} 2>&1"


rule ch7a_data:
    input:
        CH7A_OBS,


# Optuna study of one pipeline on one task (BeT's bins, as in chapter 5), resumable.
rule ch7a_tune:
    input:
        obs=f"{CH7A_DATA}/{{task}}/obs.hdf5",
        workers=tune_worker_files("ch7a/{task}/{pipeline}"),
    output:
        tuned=f"{RESULTS}/ch7a/{{task}}/{{pipeline}}/tuned.yaml",
        summary=f"{RESULTS}/ch7a/{{task}}/{{pipeline}}/tune/summary.json",
        history=f"{RESULTS}/ch7a/{{task}}/{{pipeline}}/tune/history.png",
    log:
        f"{LOGS}/ch7a_tune/{{task}}-{{pipeline}}.log",
    benchmark:
        f"{BENCH}/ch7a_tune/{{task}}-{{pipeline}}.tsv"
    conda:
        REAP_ENV
    threads: CH7A["train"]["threads"]
    resources:
        **MODEL_JOB,
        mem_mb=6000,
    params:
        spec=ch7a_tune_spec_json,
        space=ch7a_tune_space_json,
        settings=CH7A_TUNE_SETTINGS_JSON,
        role=tune_study_role,
    shell:
        "reap ch7a-tune --task {wildcards.task} --variant {wildcards.pipeline} --spec {params.spec:q}"
        " --space {params.space:q} --tune {params.settings:q} --obs {input.obs}"
        " {params.role} > {log} 2>&1"


# One of tune.workers jobs running trials of the study above at once (on different nodes
# under SLURM); the study's own job then only records what they found.
use rule ch7a_tune as ch7a_tune_worker with:
    input:
        obs=f"{CH7A_DATA}/{{task}}/obs.hdf5",
    output:
        f"{RESULTS}/ch7a/{{task}}/{{pipeline}}/tune/worker{{worker}}.json",
    log:
        f"{LOGS}/ch7a_tune/{{task}}-{{pipeline}}-worker{{worker}}.log",
    benchmark:
        f"{BENCH}/ch7a_tune/{{task}}-{{pipeline}}-worker{{worker}}.tsv"
    params:
        role=tune_worker_role,


# One pipeline (Table 7.1's rows: BeT, ModifiedBeT, DP, ModifiedDP) on one task, one seed.
rule ch7a_train:
    input:
        obs=f"{CH7A_DATA}/{{task}}/obs.hdf5",
        tuned=ch7a_tuned_input,
    output:
        model=f"{RESULTS}/ch7a/{{task}}/{{pipeline}}/seed{{seed}}/model.pt",
        metrics=f"{RESULTS}/ch7a/{{task}}/{{pipeline}}/seed{{seed}}/train_metrics.json",
    log:
        f"{LOGS}/ch7a_train/{{task}}-{{pipeline}}-seed{{seed}}.log",
    benchmark:
        f"{BENCH}/ch7a_train/{{task}}-{{pipeline}}-seed{{seed}}.tsv"
    conda:
        REAP_ENV
    threads: CH7A["train"]["threads"]
    resources:
        **MODEL_JOB,
        mem_mb=6000,
    params:
        spec=ch7a_spec_json,
        out_dir=lambda wc, output: os.path.dirname(output.model),
        tuned=tuned_flag,
    shell:
        "reap ch7a-train --task {wildcards.task} --pipeline {wildcards.pipeline} --spec {params.spec:q}"
        " --obs {input.obs} --seed {wildcards.seed} --out-dir {params.out_dir} {params.tuned} > {log} 2>&1"


rule ch7a_models:
    input:
        CH7A_MODELS,


# One trained pipeline rolled out from its task's shared initial states; episode 0's frames
# and slot plans are kept for the figures.
rule ch7a_evaluate:
    input:
        model=f"{RESULTS}/ch7a/{{task}}/{{pipeline}}/seed{{seed}}/model.pt",
        obs=f"{CH7A_DATA}/{{task}}/obs.hdf5",
    output:
        record=f"{RESULTS}/ch7a/{{task}}/{{pipeline}}/seed{{seed}}/rounds/round0.json",
        trace=f"{RESULTS}/ch7a/{{task}}/{{pipeline}}/seed{{seed}}/trace.npz",
    log:
        f"{LOGS}/ch7a_evaluate/{{task}}-{{pipeline}}-seed{{seed}}-round0.log",
    benchmark:
        f"{BENCH}/ch7a_evaluate/{{task}}-{{pipeline}}-seed{{seed}}-round0.tsv"
    conda:
        REAP_ENV
    threads: 1
    resources:
        **MODEL_JOB,
        mem_mb=4000,
    params:
        episodes=ROUND_PLANS["ch7a"].round_scenes,
        episode_seed=CH7A["eval"]["episode_seed"],
        horizon=CH7A["eval"]["horizon"],
        steps=(
            f"--num-inference-steps {CH7A['eval']['num_inference_steps']}"
            if CH7A["eval"]["num_inference_steps"]
            else ""
        ),
        rounds=round_args("ch7a"),
        side=side_outputs("trace"),
    shell:
        "reap ch7a-evaluate --model {input.model} --obs {input.obs} --episodes {params.episodes}"
        " --episode-seed {params.episode_seed} --horizon {params.horizon} {params.steps}"
        " {params.rounds} --out {output.record} {params.side} > {log} 2>&1"


use rule ch7a_evaluate as ch7a_evaluate_round with:
    output:
        record=f"{RESULTS}/ch7a/{{task}}/{{pipeline}}/seed{{seed}}/rounds/round{{round}}.json",
    log:
        f"{LOGS}/ch7a_evaluate/{{task}}-{{pipeline}}-seed{{seed}}-round{{round}}.log",
    benchmark:
        f"{BENCH}/ch7a_evaluate/{{task}}-{{pipeline}}-seed{{seed}}-round{{round}}.tsv"
    wildcard_constraints:
        round=r"[1-9]\d*",


rule ch7a_eval:
    input:
        merged_rounds("ch7a", lambda wc: f"{wc.task}/{wc.pipeline}"),
    output:
        f"{RESULTS}/ch7a/{{task}}/{{pipeline}}/seed{{seed}}/eval.json",
    log:
        f"{LOGS}/ch7a_eval/{{task}}-{{pipeline}}-seed{{seed}}.log",
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=500,
    shell:
        "reap merge-rounds --chapter ch7a --rounds {input} --out {output} > {log} 2>&1"


rule ch7a_table:
    input:
        CH7A_EVALS,
    output:
        csv=reported(CH7A_TABLES[0], "7a"),
        md=CH7A_TABLES[1],
    log:
        f"{LOGS}/ch7a_table/table_7_1.log",
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=500,
    params:
        tasks=" ".join(CH7A_TASKS),
    shell:
        "reap ch7a-table --evals {input} --tasks {params.tasks} --out-csv {output.csv} --out-md {output.md} > {log} 2>&1"


rule ch7a_figures:
    input:
        CH7A_FIGURE_TRACES,
    output:
        [reported(f, "7a") if f.endswith(".png") else f for f in CH7A_FIGURES],
    log:
        f"{LOGS}/ch7a_figures/figures.log",
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=1000,
    params:
        tasks=" ".join(CH7A_TASKS),
        sequence_task=CH7A["figure"]["sequence_task"],
        slot=CH7A["figure"]["slot"],
        frames=CH7A["figure"]["frames"],
        top_k=CH7A["figure"]["top_k"],
        out_dir=lambda wc, output: os.path.dirname(output[0]),
    shell:
        "reap ch7a-figures --traces {input} --tasks {params.tasks} --sequence-task {params.sequence_task}"
        " --slot {params.slot} --frames {params.frames} --top-k {params.top_k} --out-dir {params.out_dir}"
        " > {log} 2>&1"


rule ch7a:
    input:
        CH7A_TABLES,
        CH7A_FIGURES,
