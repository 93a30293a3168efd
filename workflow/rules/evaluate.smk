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
