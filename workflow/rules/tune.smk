# Hyperparameter search: one Optuna study per variant; its best parameters feed training.
# A changed search space (or objective) is a new study and a new tuned.yaml, so tuning and
# everything after it rerun, and nothing else.


rule ch4_tune:
    input:
        random=ch4_train_data("random"),
        expert=ch4_train_data("expert"),
    output:
        tuned=f"{RESULTS}/ch4/{{variant}}/tuned.yaml",
        summary=f"{RESULTS}/ch4/{{variant}}/tune/summary.json",
        history=f"{RESULTS}/ch4/{{variant}}/tune/history.png",
    params:
        spec=ch4_tune_spec_json,
        space=CH4_TUNE_SPACE_JSON,
        settings=CH4_TUNE_SETTINGS_JSON,
        summary_dir=lambda wc, output: os.path.dirname(output.summary),
    log:
        f"{LOGS}/ch4_tune/{{variant}}.log",
    benchmark:
        f"{BENCH}/ch4_tune/{{variant}}.tsv"
    conda:
        REAP_ENV
    threads: CH4["train"]["threads"]
    resources:
        mem_mb=4000,
    shell:
        "reap ch4-tune --variant {wildcards.variant} --spec {params.spec:q}"
        " --space {params.space:q} --tune {params.settings:q}"
        " --random-data {input.random} --expert-data {input.expert}"
        " --out {output.tuned} --summary-dir {params.summary_dir} > {log} 2>&1"


# Chapter 5: the variants named in tune.ch5.space (BeT's action bins, as in the thesis).


rule ch5_tune:
    input:
        data=CH5_SHARDS,
    output:
        tuned=f"{RESULTS}/ch5/{{arch}}/tuned.yaml",
        summary=f"{RESULTS}/ch5/{{arch}}/tune/summary.json",
        history=f"{RESULTS}/ch5/{{arch}}/tune/history.png",
    params:
        spec=ch5_tune_spec_json,
        space=ch5_tune_space_json,
        settings=CH5_TUNE_SETTINGS_JSON,
        summary_dir=lambda wc, output: os.path.dirname(output.summary),
    log:
        f"{LOGS}/ch5_tune/{{arch}}.log",
    benchmark:
        f"{BENCH}/ch5_tune/{{arch}}.tsv"
    conda:
        REAP_ENV
    threads: CH5["train"]["threads"]
    resources:
        mem_mb=6000,
    shell:
        "reap ch5-tune --variant {wildcards.arch} --spec {params.spec:q}"
        " --space {params.space:q} --tune {params.settings:q} --data {input.data}"
        " --out {output.tuned} --summary-dir {params.summary_dir} > {log} 2>&1"


# Chapter 6: the spiral-trained approaches named in tune.ch6.space (validation
# target-position error).


rule ch6_tune:
    input:
        data=CH6_SPIRALS,
    output:
        tuned=f"{RESULTS}/ch6/{{learner}}/tuned.yaml",
        summary=f"{RESULTS}/ch6/{{learner}}/tune/summary.json",
        history=f"{RESULTS}/ch6/{{learner}}/tune/history.png",
    params:
        spec=lambda wc: json.dumps(ch6_tune_spec(config, wc.learner), sort_keys=True),
        space=lambda wc: json.dumps(TUNE["ch6"]["space"][wc.learner], sort_keys=True),
        settings=CH6_TUNE_SETTINGS_JSON,
        summary_dir=lambda wc, output: os.path.dirname(output.summary),
    log:
        f"{LOGS}/ch6_tune/{{learner}}.log",
    benchmark:
        f"{BENCH}/ch6_tune/{{learner}}.tsv"
    conda:
        REAP_ENV
    threads: CH6["train"]["threads"]
    resources:
        mem_mb=6000,
    shell:
        "reap ch6-tune --variant {wildcards.learner} --spec {params.spec:q}"
        " --space {params.space:q} --tune {params.settings:q} --data {input.data}"
        " --out {output.tuned} --summary-dir {params.summary_dir} > {log} 2>&1"
