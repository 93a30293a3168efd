# Chapter 6: one-shot visual servoing (Table 6.2, Figs 6.8-6.10). Code: src/reap/ch6.
# Paths and parameters: the chapter's section of rules/common.smk.


localrules:
    ch6,
    ch6_eval,
    ch6_table,
    ch6_figures,
    ch6_diagnosis_figure,


# ---------------------------------------------------------------- data ----------------


# Chapter 6 data: conical spirals up from the grasp pose, the one expert demonstration,
# and the rendered, automatically labelled images yolo-vs's detector learns from.


rule ch6_spiral:
    output:
        f"{CH6_DATA}/spirals{{shard}}.hdf5",
    log:
        f"{LOGS}/ch6_spiral/spirals{{shard}}.log",
    benchmark:
        f"{BENCH}/ch6_spiral/spirals{{shard}}.tsv"
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=2000,
    params:
        seed=CH6["data"]["seed"],
        indices=lambda wc: " ".join(str(i) for i in ch6_shard_spirals(config, int(wc.shard))),
        pairs=CH6["data"]["pairs_per_spiral"],
        depth_mm=CH6["data"]["depth_mm"],
    shell:
        "reap ch6-spiral --seed {params.seed} --indices {params.indices} --pairs {params.pairs}"
        " --depth-mm {params.depth_mm} --out {output} > {log} 2>&1"


rule ch6_expert_demo:
    output:
        CH6_DEMO,
    log:
        f"{LOGS}/ch6_expert_demo/expert_demo.log",
    benchmark:
        f"{BENCH}/ch6_expert_demo/expert_demo.tsv"
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=1000,
    params:
        seed=CH6["data"]["demo_seed"],
    shell:
        "reap ch6-expert-demo --seed {params.seed} --out {output} > {log} 2>&1"


rule ch6_detection_data:
    output:
        CH6_DETECTION,
    log:
        f"{LOGS}/ch6_detection_data/detection.log",
    benchmark:
        f"{BENCH}/ch6_detection_data/detection.tsv"
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=2000,
    params:
        seed=CH6["data"]["detection_seed"],
        images=CH6["data"]["detection_images"],
    shell:
        "reap ch6-detection-data --seed {params.seed} --images {params.images} --out {output} > {log} 2>&1"


# ---------------------------------------------------------------- hyperparameter search ----
# One Optuna study per variant; its best parameters feed training. A changed search
# space (or objective) is a new study and a new tuned.yaml, so tuning and everything
# after it rerun, and nothing else.


# Chapter 6: the spiral-trained approaches named in tune.ch6.space (validation
# target-position error).


rule ch6_tune:
    input:
        data=CH6_SPIRALS,
        workers=tune_worker_files("ch6/{learner}"),
    output:
        tuned=f"{RESULTS}/ch6/{{learner}}/tuned.yaml",
        summary=f"{RESULTS}/ch6/{{learner}}/tune/summary.json",
        history=f"{RESULTS}/ch6/{{learner}}/tune/history.png",
    log:
        f"{LOGS}/ch6_tune/{{learner}}.log",
    benchmark:
        f"{BENCH}/ch6_tune/{{learner}}.tsv"
    conda:
        REAP_ENV
    threads: CH6["train"]["threads"]
    resources:
        **MODEL_JOB,
        mem_mb=6000,
    params:
        spec=lambda wc: json.dumps(ch6_tune_spec(config, wc.learner), sort_keys=True),
        space=lambda wc: json.dumps(TUNE["ch6"]["space"][wc.learner], sort_keys=True),
        settings=CH6_TUNE_SETTINGS_JSON,
        role=tune_study_role,
    shell:
        "reap ch6-tune --variant {wildcards.learner} --spec {params.spec:q}"
        " --space {params.space:q} --tune {params.settings:q} --data {input.data}"
        " {params.role} > {log} 2>&1"


# One of tune.workers jobs running trials of the study above at once (on different nodes
# under SLURM); the study's own job then only records what they found.
use rule ch6_tune as ch6_tune_worker with:
    input:
        data=CH6_SPIRALS,
    output:
        f"{RESULTS}/ch6/{{learner}}/tune/worker{{worker}}.json",
    log:
        f"{LOGS}/ch6_tune/{{learner}}-worker{{worker}}.log",
    benchmark:
        f"{BENCH}/ch6_tune/{{learner}}-worker{{worker}}.tsv"
    params:
        role=tune_worker_role,


# ---------------------------------------------------------------- training ------------


# Chapter 6 training: the servoing models on the spirals, and yolo-vs's detector on the
# labelled images; one job per approach and seed.


rule ch6_train:
    input:
        data=CH6_SPIRALS,
        tuned=tuned_input("ch6", "learner", CH6_TUNED),
    output:
        model=f"{RESULTS}/ch6/{{learner}}/seed{{seed}}/model.pt",
        metrics=f"{RESULTS}/ch6/{{learner}}/seed{{seed}}/train_metrics.json",
    log:
        f"{LOGS}/ch6_train/{{learner}}-seed{{seed}}.log",
    benchmark:
        f"{BENCH}/ch6_train/{{learner}}-seed{{seed}}.tsv"
    conda:
        REAP_ENV
    threads: CH6["train"]["threads"]
    resources:
        **MODEL_JOB,
        mem_mb=6000,
    params:
        spec=lambda wc: ch6_spec_json(wc.learner),
        out_dir=lambda wc, output: os.path.dirname(output.model),
        tuned=tuned_flag,
    shell:
        "reap ch6-train --variant {wildcards.learner} --spec {params.spec:q} --data {input.data}"
        " --seed {wildcards.seed} --out-dir {params.out_dir} {params.tuned} > {log} 2>&1"


rule ch6_train_detector:
    input:
        data=CH6_DETECTION,
    output:
        model=f"{RESULTS}/ch6/yolo-vs/seed{{seed}}/model.pt",
        metrics=f"{RESULTS}/ch6/yolo-vs/seed{{seed}}/train_metrics.json",
    log:
        f"{LOGS}/ch6_train_detector/seed{{seed}}.log",
    benchmark:
        f"{BENCH}/ch6_train_detector/seed{{seed}}.tsv"
    conda:
        REAP_ENV
    threads: 1
    resources:
        **MODEL_JOB,
        mem_mb=3000,
    params:
        spec=ch6_spec_json("yolo-vs"),
        out_dir=lambda wc, output: os.path.dirname(output.model),
    shell:
        "reap ch6-train-detector --spec {params.spec:q} --data {input.data}"
        " --seed {wildcards.seed} --out-dir {params.out_dir} > {log} 2>&1"


# ---------------------------------------------------------------- evaluation ----------


# Chapter 6 evaluation: servo until the prediction is within 1 mm, then replay the
# expert's grasp-twist-lift; the same trials for every approach and seed.


rule ch6_evaluate:
    input:
        model=f"{RESULTS}/ch6/{{approach}}/seed{{seed}}/model.pt",
        demo=CH6_DEMO,
    output:
        record=f"{RESULTS}/ch6/{{approach}}/seed{{seed}}/rounds/round0.json",
        trace=f"{RESULTS}/ch6/{{approach}}/seed{{seed}}/trace.npz",
        offline=f"{RESULTS}/ch6/{{approach}}/seed{{seed}}/offline.npz",
        embeddings=f"{RESULTS}/ch6/{{approach}}/seed{{seed}}/embeddings.npz",
        visited=f"{RESULTS}/ch6/{{approach}}/seed{{seed}}/visited.npz",
    log:
        f"{LOGS}/ch6_evaluate/{{approach}}-seed{{seed}}-round0.log",
    benchmark:
        f"{BENCH}/ch6_evaluate/{{approach}}-seed{{seed}}-round0.tsv"
    conda:
        REAP_ENV
    threads: 1
    resources:
        **MODEL_JOB,
        mem_mb=3000,
    params:
        trials=ROUND_PLANS["ch6"].round_scenes,
        eval_seed=CH6["eval"]["eval_seed"],
        max_servo_seconds=CH6["eval"]["max_servo_seconds"],
        rounds=round_args("ch6"),
        side=side_outputs("trace", "offline", "embeddings", "visited"),
    shell:
        "reap ch6-evaluate --variant {wildcards.approach} --model {input.model} --demo {input.demo}"
        " --trials {params.trials} --eval-seed {params.eval_seed} --seed {wildcards.seed}"
        " --max-servo-seconds {params.max_servo_seconds} {params.rounds} --out {output.record}"
        " {params.side} > {log} 2>&1"


use rule ch6_evaluate as ch6_evaluate_round with:
    output:
        record=f"{RESULTS}/ch6/{{approach}}/seed{{seed}}/rounds/round{{round}}.json",
    log:
        f"{LOGS}/ch6_evaluate/{{approach}}-seed{{seed}}-round{{round}}.log",
    benchmark:
        f"{BENCH}/ch6_evaluate/{{approach}}-seed{{seed}}-round{{round}}.tsv"
    wildcard_constraints:
        round=r"[1-9]\d*",


rule ch6_eval:
    input:
        merged_rounds("ch6", lambda wc: wc.approach),
    output:
        f"{RESULTS}/ch6/{{approach}}/seed{{seed}}/eval.json",
    log:
        f"{LOGS}/ch6_eval/{{approach}}-seed{{seed}}.log",
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=500,
    shell:
        "reap merge-rounds --chapter ch6 --rounds {input} --out {output} > {log} 2>&1"


rule ch6_evaluate_baseline:
    input:
        demo=CH6_DEMO,
    output:
        f"{RESULTS}/ch6/baselines/{{baseline}}/eval.json",
    log:
        f"{LOGS}/ch6_evaluate_baseline/{{baseline}}.log",
    benchmark:
        f"{BENCH}/ch6_evaluate_baseline/{{baseline}}.tsv"
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=2000,
    params:
        trials=CH6["eval"]["trials"],
        eval_seed=CH6["eval"]["eval_seed"],
        max_servo_seconds=CH6["eval"]["max_servo_seconds"],
    shell:
        "reap ch6-evaluate-baseline --baseline {wildcards.baseline} --demo {input.demo} --trials {params.trials}"
        " --eval-seed {params.eval_seed} --max-servo-seconds {params.max_servo_seconds} --out {output} > {log} 2>&1"


# The simulated gripper's grasp envelope: the replayed grasp from offsets around the grasp point.
rule ch6_envelope:
    input:
        demo=CH6_DEMO,
    output:
        png=reported(CH6_ENVELOPE[0], 6),
        pdf=CH6_ENVELOPE[1],
        json=CH6_ENVELOPE[2],
    log:
        f"{LOGS}/ch6_envelope/envelope.log",
    benchmark:
        f"{BENCH}/ch6_envelope/envelope.tsv"
    conda:
        REAP_ENV
    threads: 1
    resources:
        **MODEL_JOB,
        mem_mb=2000,
    params:
        dxy=" ".join(str(v) for v in CH6["envelope"]["dxy_mm"]),
        dz=" ".join(str(v) for v in CH6["envelope"]["dz_mm"]),
        trials=CH6["envelope"]["trials"],
        seed=CH6["envelope"]["seed"],
    shell:
        "reap ch6-envelope --demo {input.demo} --dxy-mm {params.dxy} --dz-mm {params.dz} --trials {params.trials}"
        " --seed {params.seed} --out-json {output.json} --out-png {output.png} --out-pdf {output.pdf} > {log} 2>&1"


# Why a learned model fails: its height error along the descent, on the held-out spirals
# and on the states its own rollouts visited, beside what the z reading alone gives.
rule ch6_diagnose:
    input:
        model=f"{RESULTS}/ch6/{{learner}}/seed{{seed}}/model.pt",
        visited=f"{RESULTS}/ch6/{{learner}}/seed{{seed}}/visited.npz",
        data=CH6_SPIRALS,
    output:
        f"{RESULTS}/ch6/{{learner}}/seed{{seed}}/diagnosis.json",
    log:
        f"{LOGS}/ch6_diagnose/{{learner}}-seed{{seed}}.log",
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=3000,
    shell:
        "reap ch6-diagnose --model {input.model} --visited {input.visited} --data {input.data}"
        " --out {output} > {log} 2>&1"


rule ch6_diagnosis_figure:
    input:
        [d for d in CH6_DIAGNOSES if f"/seed{CH6['figure']['seed']}/" in d],
    output:
        png=reported(CH6_DIAGNOSIS_FIGURE[0], 6),
        pdf=CH6_DIAGNOSIS_FIGURE[1],
    log:
        f"{LOGS}/ch6_diagnosis_figure/fig_6_diagnosis.log",
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=500,
    shell:
        "reap ch6-diagnosis-figure --diagnoses {input} --out-png {output.png} --out-pdf {output.pdf} > {log} 2>&1"


# Failure causes are read against the grasp envelope measured in the same run.
rule ch6_table:
    input:
        evals=CH6_EVALS + CH6_BASELINE_EVALS,
        envelope=CH6_ENVELOPE[2],
    output:
        csv=reported(CH6_TABLES[0], 6),
        md=CH6_TABLES[1],
        causes=reported(CH6_TABLES[2], 6),
    log:
        f"{LOGS}/ch6_table/table_6_2.log",
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=500,
    shell:
        "reap ch6-table --evals {input.evals} --envelope {input.envelope} --out-csv {output.csv}"
        " --out-md {output.md} --out-causes {output.causes} > {log} 2>&1"


rule ch6_figures:
    input:
        offline=[ch6_figure_file(a, "offline.npz") for a in CH6_LEARNED],
        agent=ch6_figure_file(CH6["figure"]["approach"], "trace.npz"),
        embeddings=[ch6_figure_file(a, "embeddings.npz") for a in CH6_LEARNED],
    output:
        [reported(f, 6) if f.endswith(".png") else f for f in CH6_FIGURES],
    log:
        f"{LOGS}/ch6_figures/figures.log",
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=1000,
    params:
        agent=CH6["figure"]["approach"],
        out_dir=lambda wc, output: os.path.dirname(output[0]),
    shell:
        "reap ch6-figures --offline {input.offline} --agent-trace {input.agent} --agent {params.agent}"
        " --embeddings {input.embeddings} --out-dir {params.out_dir} > {log} 2>&1"


# `snakemake ch6`: the chapter's tables and figures (its findings are in results/findings.md, `snakemake decide`).
rule ch6:
    input:
        CH6_TABLES,
        CH6_FIGURE_FILES,
        CH6_DIAGNOSES,
