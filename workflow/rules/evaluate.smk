# Chapter 4 evaluation: rollouts on the fixed evaluation episodes shared by every variant.


rule ch4_evaluate:
    input:
        model=f"{RESULTS}/ch4/{{variant}}/seed{{seed}}/model.pt",
    output:
        eval=f"{RESULTS}/ch4/{{variant}}/seed{{seed}}/eval.json",
        trace=f"{RESULTS}/ch4/{{variant}}/seed{{seed}}/trace.npz",
    params:
        randomisation=ch4_randomisation,
        episodes=CH4["eval"]["episodes"],
        episode_seed=CH4["eval"]["episode_seed"],
        max_steps=CH4["eval"]["max_steps"],
    log:
        f"{LOGS}/ch4_evaluate/{{variant}}-seed{{seed}}.log",
    benchmark:
        f"{BENCH}/ch4_evaluate/{{variant}}-seed{{seed}}.tsv"
    conda:
        REAP_ENV
    threads: 1
    resources:
        mem_mb=2000,
    shell:
        "reap ch4-evaluate --variant {wildcards.variant} --model {input.model}"
        " --randomisation {params.randomisation} --episodes {params.episodes}"
        " --episode-seed {params.episode_seed} --max-steps {params.max_steps}"
        " --seed {wildcards.seed} --out {output.eval} --trace {output.trace} > {log} 2>&1"


rule ch4_expert_trace:
    output:
        f"{RESULTS}/ch4/expert_trace/{{randomisation}}.npz",
    params:
        episode_seed=CH4["eval"]["episode_seed"],
        max_steps=CH4["eval"]["max_steps"],
    log:
        f"{LOGS}/ch4_expert_trace/{{randomisation}}.log",
    benchmark:
        f"{BENCH}/ch4_expert_trace/{{randomisation}}.tsv"
    conda:
        REAP_ENV
    threads: 1
    resources:
        mem_mb=1000,
    shell:
        "reap ch4-expert-trace --randomisation {wildcards.randomisation}"
        " --episode-seed {params.episode_seed} --max-steps {params.max_steps}"
        " --out {output} > {log} 2>&1"


# Chapter 5 evaluation: the same trials (cycling mock-ups 1-5) for every architecture.


rule ch5_evaluate:
    input:
        model=f"{RESULTS}/ch5/{{arch}}/seed{{seed}}/model.pt",
    output:
        eval=f"{RESULTS}/ch5/{{arch}}/seed{{seed}}/eval.json",
        trace=f"{RESULTS}/ch5/{{arch}}/seed{{seed}}/trace.npz",
        embeddings=f"{RESULTS}/ch5/{{arch}}/seed{{seed}}/embeddings.npz",
    params:
        trials=CH5["eval"]["trials"],
        eval_seed=CH5["eval"]["eval_seed"],
        max_seconds=CH5["eval"]["max_seconds"],
        embedding_trials=CH5["eval"]["embedding_trials"],
        inference_steps=(
            f"--num-inference-steps {CH5['eval']['num_inference_steps']}"
            if CH5["eval"]["num_inference_steps"]
            else ""
        ),
    log:
        f"{LOGS}/ch5_evaluate/{{arch}}-seed{{seed}}.log",
    benchmark:
        f"{BENCH}/ch5_evaluate/{{arch}}-seed{{seed}}.tsv"
    conda:
        REAP_ENV
    threads: 1
    resources:
        mem_mb=3000,
    shell:
        "reap ch5-evaluate --variant {wildcards.arch} --model {input.model}"
        " --trials {params.trials} --eval-seed {params.eval_seed} --seed {wildcards.seed}"
        " --max-seconds {params.max_seconds} --embedding-trials {params.embedding_trials}"
        " {params.inference_steps} --out {output.eval} --trace {output.trace}"
        " --embeddings {output.embeddings} > {log} 2>&1"


rule ch5_expert_trace:
    output:
        trace=CH5_EXPERT_TRACE,
        eval=CH5_EXPERT_EVAL,
    params:
        trials=CH5["eval"]["trials"],
        eval_seed=CH5["eval"]["eval_seed"],
        max_seconds=CH5["eval"]["max_seconds"],
    log:
        f"{LOGS}/ch5_expert_trace/trial0.log",
    benchmark:
        f"{BENCH}/ch5_expert_trace/trial0.tsv"
    conda:
        REAP_ENV
    threads: 1
    resources:
        mem_mb=1000,
    shell:
        "reap ch5-expert-trace --eval-seed {params.eval_seed} --trials {params.trials}"
        " --max-seconds {params.max_seconds} --out {output.trace} --out-eval {output.eval} > {log} 2>&1"


# Chapter 6 evaluation: servo until the prediction is within 1 mm, then replay the
# expert's grasp-twist-lift; the same trials for every approach and seed.


rule ch6_evaluate:
    input:
        model=f"{RESULTS}/ch6/{{approach}}/seed{{seed}}/model.pt",
        demo=CH6_DEMO,
    output:
        eval=f"{RESULTS}/ch6/{{approach}}/seed{{seed}}/eval.json",
        trace=f"{RESULTS}/ch6/{{approach}}/seed{{seed}}/trace.npz",
        offline=f"{RESULTS}/ch6/{{approach}}/seed{{seed}}/offline.npz",
        embeddings=f"{RESULTS}/ch6/{{approach}}/seed{{seed}}/embeddings.npz",
    params:
        trials=CH6["eval"]["trials"],
        eval_seed=CH6["eval"]["eval_seed"],
        max_servo_seconds=CH6["eval"]["max_servo_seconds"],
    log:
        f"{LOGS}/ch6_evaluate/{{approach}}-seed{{seed}}.log",
    benchmark:
        f"{BENCH}/ch6_evaluate/{{approach}}-seed{{seed}}.tsv"
    conda:
        REAP_ENV
    threads: 1
    resources:
        mem_mb=3000,
    shell:
        "reap ch6-evaluate --variant {wildcards.approach} --model {input.model} --demo {input.demo}"
        " --trials {params.trials} --eval-seed {params.eval_seed} --seed {wildcards.seed}"
        " --max-servo-seconds {params.max_servo_seconds} --out {output.eval} --trace {output.trace}"
        " --offline {output.offline} --embeddings {output.embeddings} > {log} 2>&1"
