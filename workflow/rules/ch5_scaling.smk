# Chapter 5 data scaling: success against the number of demonstrations, for the variants
# in ch5.scaling.variants, three seeds each (results/ch5/fig_5_scaling.png; its own
# target, not part of `all`). The same commands as Table 5.1's jobs, on the study's own
# demonstrations; each model trains on the first N of them.


use rule ch5_generate as ch5_scaling_generate with:
    output:
        f"{RESULTS}/ch5/scaling/data/shard{{shard}}.hdf5",
    params:
        mockups=" ".join(str(m) for m in CH5["data"]["mockups"]),
        episodes=SCALING["episodes_per_shard"],
        seed=lambda wc: ch5_shard_seed(config, int(wc.shard), study="scaling"),
        offsets=CH5["data"]["offsets_per_demo"] or 0,
    log:
        f"{LOGS}/ch5_scaling_generate/shard{{shard}}.log",
    benchmark:
        f"{BENCH}/ch5_scaling_generate/shard{{shard}}.tsv"


use rule ch5_train as ch5_scaling_train with:
    input:
        data=CH5_SCALING_SHARDS,
    output:
        model=f"{RESULTS}/ch5/scaling/{{arch}}/n{{demos}}/seed{{seed}}/model.pt",
        metrics=f"{RESULTS}/ch5/scaling/{{arch}}/n{{demos}}/seed{{seed}}/train_metrics.json",
    params:
        spec=ch5_scaling_spec_json,
        out_dir=lambda wc, output: os.path.dirname(output.model),
        tuned="",
    log:
        f"{LOGS}/ch5_scaling_train/{{arch}}-n{{demos}}-seed{{seed}}.log",
    benchmark:
        f"{BENCH}/ch5_scaling_train/{{arch}}-n{{demos}}-seed{{seed}}.tsv"


use rule ch5_evaluate as ch5_scaling_evaluate with:
    input:
        model=f"{RESULTS}/ch5/scaling/{{arch}}/n{{demos}}/seed{{seed}}/model.pt",
    output:
        eval=f"{RESULTS}/ch5/scaling/{{arch}}/n{{demos}}/seed{{seed}}/eval.json",
        trace=f"{RESULTS}/ch5/scaling/{{arch}}/n{{demos}}/seed{{seed}}/trace.npz",
        embeddings=f"{RESULTS}/ch5/scaling/{{arch}}/n{{demos}}/seed{{seed}}/embeddings.npz",
    log:
        f"{LOGS}/ch5_scaling_evaluate/{{arch}}-n{{demos}}-seed{{seed}}.log",
    benchmark:
        f"{BENCH}/ch5_scaling_evaluate/{{arch}}-n{{demos}}-seed{{seed}}.tsv"


rule ch5_scaling_figure:
    input:
        CH5_SCALING_EVALS,
    output:
        png=CH5_SCALING_OUTPUTS[0],
        pdf=CH5_SCALING_OUTPUTS[1],
        csv=CH5_SCALING_OUTPUTS[2],
    log:
        f"{LOGS}/ch5_scaling_figure/figure.log",
    conda:
        REAP_ENV
    threads: 1
    resources:
        mem_mb=500,
    shell:
        "reap ch5-scaling-figure --evals {input} --out-png {output.png} --out-pdf {output.pdf}"
        " --out-csv {output.csv} > {log} 2>&1"
