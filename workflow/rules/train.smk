# Chapter 4 training: VAE + MLP behavioural cloning, three stages, one job per variant and seed.


rule ch4_train:
    input:
        random=ch4_train_data("random"),
        expert=ch4_train_data("expert"),
        tuned=ch4_tuned_input,
    output:
        model=f"{RESULTS}/ch4/{{variant}}/seed{{seed}}/model.pt",
        metrics=f"{RESULTS}/ch4/{{variant}}/seed{{seed}}/train_metrics.json",
    params:
        spec=ch4_spec_json,
        out_dir=lambda wc, output: os.path.dirname(output.model),
        tuned=ch4_tuned_flag,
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
