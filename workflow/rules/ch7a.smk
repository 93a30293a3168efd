# Chapter 7a: robomimic Lift, Can and Square in robosuite (Table 7.1). Code: src/reap/ch7a.
# So far the data stage and training: `snakemake --cores all ch7a_data` / `ch7a_models`.
# Paths: rules/common.smk.


localrules:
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


# One pipeline (Table 7.1's rows: BeT, ModifiedBeT, DP, ModifiedDP) on one task, one seed.
rule ch7a_train:
    input:
        f"{CH7A_DATA}/{{task}}/obs.hdf5",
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
        mem_mb=6000,
    params:
        spec=ch7a_spec_json,
        out_dir=lambda wc, output: os.path.dirname(output.model),
    shell:
        "reap ch7a-train --task {wildcards.task} --pipeline {wildcards.pipeline} --spec {params.spec:q}"
        " --obs {input} --seed {wildcards.seed} --out-dir {params.out_dir} > {log} 2>&1"


rule ch7a_models:
    input:
        CH7A_MODELS,
