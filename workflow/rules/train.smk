# Chapter 4 training: VAE + MLP behavioural cloning, three stages, one job per variant and seed.


rule ch4_train:
    input:
        random=ch4_train_data("random"),
        expert=ch4_train_data("expert"),
        tuned=tuned_input("ch4", "variant", CH4_TUNED),
    output:
        model=f"{RESULTS}/ch4/{{variant}}/seed{{seed}}/model.pt",
        metrics=f"{RESULTS}/ch4/{{variant}}/seed{{seed}}/train_metrics.json",
    params:
        spec=ch4_spec_json,
        out_dir=lambda wc, output: os.path.dirname(output.model),
        tuned=tuned_flag,
    log:
        f"{LOGS}/ch4_train/{{variant}}-seed{{seed}}.log",
    benchmark:
        f"{BENCH}/ch4_train/{{variant}}-seed{{seed}}.tsv"
    conda:
        REAP_ENV
    threads: CH4["train"]["threads"]
    resources:
        mem_mb=4000,
    shell:
        "reap ch4-train --variant {wildcards.variant} --spec {params.spec:q}"
        " --random-data {input.random} --expert-data {input.expert}"
        " --seed {wildcards.seed} --out-dir {params.out_dir} {params.tuned} > {log} 2>&1"


# Chapter 5 training: one Table 5.1 architecture and seed per job, end to end.


rule ch5_train:
    input:
        data=CH5_SHARDS,
        tuned=tuned_input("ch5", "arch", CH5_TUNED),
    output:
        model=f"{RESULTS}/ch5/{{arch}}/seed{{seed}}/model.pt",
        metrics=f"{RESULTS}/ch5/{{arch}}/seed{{seed}}/train_metrics.json",
    params:
        spec=ch5_spec_json,
        out_dir=lambda wc, output: os.path.dirname(output.model),
        tuned=tuned_flag,
    log:
        f"{LOGS}/ch5_train/{{arch}}-seed{{seed}}.log",
    benchmark:
        f"{BENCH}/ch5_train/{{arch}}-seed{{seed}}.tsv"
    conda:
        REAP_ENV
    threads: CH5["train"]["threads"]
    resources:
        mem_mb=6000,
    shell:
        "reap ch5-train --variant {wildcards.arch} --spec {params.spec:q} --data {input.data}"
        " --seed {wildcards.seed} --out-dir {params.out_dir} {params.tuned} > {log} 2>&1"


# Chapter 6 training: the servoing models on the spirals, and yolo-vs's detector on the
# labelled images; one job per approach and seed.


rule ch6_train:
    input:
        data=CH6_SPIRALS,
        tuned=tuned_input("ch6", "learner", CH6_TUNED),
    output:
        model=f"{RESULTS}/ch6/{{learner}}/seed{{seed}}/model.pt",
        metrics=f"{RESULTS}/ch6/{{learner}}/seed{{seed}}/train_metrics.json",
    params:
        spec=lambda wc: ch6_spec_json(wc.learner),
        out_dir=lambda wc, output: os.path.dirname(output.model),
        tuned=tuned_flag,
    log:
        f"{LOGS}/ch6_train/{{learner}}-seed{{seed}}.log",
    benchmark:
        f"{BENCH}/ch6_train/{{learner}}-seed{{seed}}.tsv"
    conda:
        REAP_ENV
    threads: CH6["train"]["threads"]
    resources:
        mem_mb=6000,
    shell:
        "reap ch6-train --variant {wildcards.learner} --spec {params.spec:q} --data {input.data}"
        " --seed {wildcards.seed} --out-dir {params.out_dir} {params.tuned} > {log} 2>&1"


rule ch6_train_detector:
    input:
        data=CH6_DETECTION,
    output:
        model=f"{RESULTS}/ch6/yolo-vs/seed{{seed}}/model.pt",
        metrics=f"{RESULTS}/ch6/yolo-vs/seed{{seed}}/train_metrics.json",
    params:
        spec=ch6_spec_json("yolo-vs"),
        out_dir=lambda wc, output: os.path.dirname(output.model),
    log:
        f"{LOGS}/ch6_train_detector/seed{{seed}}.log",
    benchmark:
        f"{BENCH}/ch6_train_detector/seed{{seed}}.tsv"
    conda:
        REAP_ENV
    threads: 1
    resources:
        mem_mb=3000,
    shell:
        "reap ch6-train-detector --spec {params.spec:q} --data {input.data}"
        " --seed {wildcards.seed} --out-dir {params.out_dir} > {log} 2>&1"
