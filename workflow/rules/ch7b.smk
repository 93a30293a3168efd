# Chapter 7b: goal-conditioned mushroom picking in chapter 5's xArm scene (Tables 7.2, 7.3).
# Code: src/reap/ch7b.  `snakemake --cores all ch7b` (or its stages: ch7b_data, ch7b_models).
# Paths: rules/common.smk.


localrules:
    ch7b_eval,
    ch7b,
    ch7b_data,
    ch7b_models,


# One shard of expert demonstrations among several mock-ups, the target pixel tracked on
# every rendered frame.
rule ch7b_shard:
    output:
        f"{CH7B_DATA}/shard{{shard}}.hdf5",
    log:
        f"{LOGS}/ch7b_shard/shard{{shard}}.log",
    benchmark:
        f"{BENCH}/ch7b_shard/shard{{shard}}.tsv"
    wildcard_constraints:
        shard=r"\d+",
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=3000,
    params:
        demos=lambda wc: CH7B_SHARD_DEMOS[int(wc.shard)],
        seed=lambda wc: ch7b_shard_seed(config, int(wc.shard)),
        offsets=(f"--offsets-per-demo {CH7B['data']['offsets_per_demo']}" if CH7B["data"]["offsets_per_demo"] else ""),
        scene=CH7B_SCENE_JSON,
        tracker=CH7B_TRACKER_JSON,
    shell:
        "reap ch7b-data --demos {params.demos} --seed {params.seed} {params.offsets}"
        " --scene {params.scene:q} --tracker {params.tracker:q} --out {output} > {log} 2>&1"


rule ch7b_data:
    input:
        CH7B_SHARDS,


rule ch7b_train:
    input:
        CH7B_SHARDS,
    output:
        model=f"{CH7B_RUN_DIR}/model.pt",
        metrics=f"{CH7B_RUN_DIR}/train_metrics.json",
    log:
        f"{LOGS}/ch7b_train/{{gpipeline}}-{{mode}}-seed{{seed}}.log",
    benchmark:
        f"{BENCH}/ch7b_train/{{gpipeline}}-{{mode}}-seed{{seed}}.tsv"
    conda:
        REAP_ENV
    threads: CH7B["train"]["threads"]
    resources:
        **MODEL_JOB,
        mem_mb=6000,
    params:
        spec=ch7b_spec_json,
        out_dir=lambda wc, output: os.path.dirname(output.model),
    shell:
        "reap ch7b-train --pipeline {wildcards.gpipeline} --spec {params.spec:q} --shards {input}"
        " --seed {wildcards.seed} --out-dir {params.out_dir} > {log} 2>&1"


rule ch7b_models:
    input:
        CH7B_MODELS,


# One trained pipeline rolled out on the shared scenes, the tracker fed at the camera rate;
# trial 0's tracked and true pixels are kept for the drift figure.
rule ch7b_evaluate:
    input:
        model=f"{CH7B_RUN_DIR}/model.pt",
    output:
        record=f"{CH7B_RUN_DIR}/rounds/round0.json",
        trace=f"{CH7B_RUN_DIR}/trace.npz",
    log:
        f"{LOGS}/ch7b_evaluate/{{gpipeline}}-{{mode}}-seed{{seed}}-round0.log",
    benchmark:
        f"{BENCH}/ch7b_evaluate/{{gpipeline}}-{{mode}}-seed{{seed}}-round0.tsv"
    conda:
        REAP_ENV
    threads: 1
    resources:
        **MODEL_JOB,
        mem_mb=4000,
    params:
        trials=ROUND_PLANS["ch7b"].round_scenes,
        episode_seed=CH7B["eval"]["episode_seed"],
        max_seconds=CH7B["eval"]["max_seconds"],
        tracker_hz=CH7B["tracker"]["rate_hz"],
        steps=(
            f"--num-inference-steps {CH7B['eval']['num_inference_steps']}"
            if CH7B["eval"]["num_inference_steps"]
            else ""
        ),
        scene=CH7B_SCENE_JSON,
        tracker=CH7B_TRACKER_JSON,
        rounds=round_args("ch7b"),
        side=side_outputs("trace"),
    shell:
        "reap ch7b-evaluate --model {input.model} --trials {params.trials} --episode-seed {params.episode_seed}"
        " --max-seconds {params.max_seconds} --tracker-hz {params.tracker_hz} {params.steps}"
        " --scene {params.scene:q} --tracker {params.tracker:q} {params.rounds} --out {output.record}"
        " {params.side} > {log} 2>&1"


use rule ch7b_evaluate as ch7b_evaluate_round with:
    output:
        record=f"{CH7B_RUN_DIR}/rounds/round{{round}}.json",
    log:
        f"{LOGS}/ch7b_evaluate/{{gpipeline}}-{{mode}}-seed{{seed}}-round{{round}}.log",
    benchmark:
        f"{BENCH}/ch7b_evaluate/{{gpipeline}}-{{mode}}-seed{{seed}}-round{{round}}.tsv"
    wildcard_constraints:
        round=r"[1-9]\d*",


rule ch7b_eval:
    input:
        merged_rounds("ch7b", lambda wc: f"{wc.gpipeline}/{wc.mode}"),
    output:
        f"{CH7B_RUN_DIR}/eval.json",
    log:
        f"{LOGS}/ch7b_eval/{{gpipeline}}-{{mode}}-seed{{seed}}.log",
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=500,
    shell:
        "reap merge-rounds --chapter ch7b --rounds {input} --out {output} > {log} 2>&1"


rule ch7b_readout:
    input:
        model=f"{CH7B_RUN_DIR}/model.pt",
        shards=CH7B_SHARDS,
    output:
        f"{CH7B_RUN_DIR}/readout.json",
    log:
        f"{LOGS}/ch7b_readout/{{gpipeline}}-{{mode}}-seed{{seed}}.log",
    benchmark:
        f"{BENCH}/ch7b_readout/{{gpipeline}}-{{mode}}-seed{{seed}}.tsv"
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=3000,
    params:
        valid_fraction=CH7B["train"]["valid_fraction"],
    shell:
        "reap ch7b-readout --model {input.model} --shards {input.shards}"
        " --valid-fraction {params.valid_fraction} --out {output} > {log} 2>&1"


# ---------------------------------------------------------------- tables and figures ----


rule ch7b_tables:
    input:
        evals=CH7B_EVALS,
        readouts=CH7B_READOUTS,
    output:
        csv=reported(CH7B_TABLES[0], "7b"),
        md=CH7B_TABLES[1],
        pairs=CH7B_TABLES[2],
    log:
        f"{LOGS}/ch7b_tables/table_7_2.log",
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=500,
    shell:
        "reap ch7b-tables --evals {input.evals} --readouts {input.readouts} --out-csv {output.csv} --out-pairs-csv {output.pairs}"
        " --out-md {output.md} > {log} 2>&1"


rule ch7b_figures:
    input:
        shard=CH7B_SHARDS[0],
        traces=CH7B_DRIFT_TRACES,
    output:
        goal_png=reported(f"{RESULTS}/ch7b/fig_7_5.png", "7b"),
        goal_pdf=f"{RESULTS}/ch7b/fig_7_5.pdf",
        drift_png=reported(f"{RESULTS}/ch7b/fig_7_drift.png", "7b"),
        drift_pdf=f"{RESULTS}/ch7b/fig_7_drift.pdf",
    log:
        f"{LOGS}/ch7b_figures/figures.log",
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=1000,
    params:
        labels=" ".join(f"{p}/{m}" for p, m in CH7B_RUNS),
        alpha=CH7B["goal"]["alpha"],
        cross=CH7B["goal"]["cross"],
    shell:
        "reap ch7b-figures --shard {input.shard} --alpha {params.alpha} --cross {params.cross}"
        " --traces {input.traces} --labels {params.labels}"
        " --out-goal-png {output.goal_png} --out-goal-pdf {output.goal_pdf}"
        " --out-drift-png {output.drift_png} --out-drift-pdf {output.drift_pdf} > {log} 2>&1"


# Figs 7.10-7.11: where the RepL slots look with the pixel drawn and with it as coordinates.
rule ch7b_slot_figures:
    input:
        traces=[path for _, path in CH7B_SLOT_RUNS],
    output:
        fig_png=reported(f"{RESULTS}/ch7b/fig_7_10.png", "7b"),
        fig_pdf=f"{RESULTS}/ch7b/fig_7_10.pdf",
        seq_png=reported(f"{RESULTS}/ch7b/fig_7_11.png", "7b"),
        seq_pdf=f"{RESULTS}/ch7b/fig_7_11.pdf",
    log:
        f"{LOGS}/ch7b_slot_figures/figures.log",
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=1000,
    params:
        modes=" ".join(mode for mode, _ in CH7B_SLOT_RUNS),
        slot=CH7B["figure"]["slot"],
        frames=CH7B["figure"]["frames"],
        top_k=CH7B["figure"]["top_k"],
        cross=CH7B["goal"]["cross"],
    shell:
        "reap ch7b-slot-figures --traces {input.traces} --modes {params.modes} --slot {params.slot}"
        " --frames {params.frames} --top-k {params.top_k} --cross {params.cross}"
        " --out-fig-png {output.fig_png} --out-fig-pdf {output.fig_pdf}"
        " --out-seq-png {output.seq_png} --out-seq-pdf {output.seq_pdf} > {log} 2>&1"


rule ch7b:
    input:
        CH7B_TABLES,
        CH7B_FIGURES,
