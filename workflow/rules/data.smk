# Chapter 4 data: scripted-expert and Ornstein-Uhlenbeck trajectories, one HDF5 shard per job.


rule ch4_generate:
    output:
        f"{RESULTS}/ch4/data/{{randomisation}}/{{kind}}/shard{{shard}}.hdf5",
    params:
        episodes=lambda wc: ch4_shard_episodes(config, wc.kind, int(wc.shard)),
        seed=lambda wc: ch4_shard_seed(config, wc.randomisation, wc.kind, int(wc.shard)),
        max_steps=CH4["data"]["max_steps"],
    log:
        f"{LOGS}/ch4_generate/{{randomisation}}-{{kind}}-shard{{shard}}.log",
    benchmark:
        f"{BENCH}/ch4_generate/{{randomisation}}-{{kind}}-shard{{shard}}.tsv"
    conda:
        REAP_ENV
    threads: 1
    resources:
        mem_mb=2000,
    shell:
        "reap ch4-generate --kind {wildcards.kind} --randomisation {wildcards.randomisation}"
        " --episodes {params.episodes} --seed {params.seed} --max-steps {params.max_steps}"
        " --out {output} > {log} 2>&1"


# Chapter 5 data: rule-based expert demonstrations on the training mock-ups (1-4), each
# recorded at ~30 Hz and sub-sampled into several 3 Hz trajectories.


rule ch5_generate:
    output:
        f"{RESULTS}/ch5/data/shard{{shard}}.hdf5",
    params:
        mockups=" ".join(str(m) for m in CH5["data"]["mockups"]),
        episodes=CH5["data"]["episodes_per_shard"],
        seed=lambda wc: ch5_shard_seed(config, int(wc.shard)),
        offsets=CH5["data"]["offsets_per_demo"] or 0,
    log:
        f"{LOGS}/ch5_generate/shard{{shard}}.log",
    benchmark:
        f"{BENCH}/ch5_generate/shard{{shard}}.tsv"
    conda:
        REAP_ENV
    threads: 1
    resources:
        mem_mb=2000,
    shell:
        "reap ch5-generate --mockups {params.mockups} --episodes {params.episodes}"
        " --seed {params.seed} --offsets-per-demo {params.offsets} --out {output} > {log} 2>&1"


# Chapter 6 data: conical spirals up from the grasp pose, the one expert demonstration,
# and the rendered, automatically labelled images yolo-vs's detector learns from.


rule ch6_spiral:
    output:
        f"{CH6_DATA}/spirals{{shard}}.hdf5",
    params:
        seed=CH6["data"]["seed"],
        indices=lambda wc: " ".join(str(i) for i in ch6_shard_spirals(config, int(wc.shard))),
        pairs=CH6["data"]["pairs_per_spiral"],
    log:
        f"{LOGS}/ch6_spiral/spirals{{shard}}.log",
    benchmark:
        f"{BENCH}/ch6_spiral/spirals{{shard}}.tsv"
    conda:
        REAP_ENV
    threads: 1
    resources:
        mem_mb=2000,
    shell:
        "reap ch6-spiral --seed {params.seed} --indices {params.indices} --pairs {params.pairs}"
        " --out {output} > {log} 2>&1"


rule ch6_expert_demo:
    output:
        CH6_DEMO,
    params:
        seed=CH6["data"]["demo_seed"],
    log:
        f"{LOGS}/ch6_expert_demo/expert_demo.log",
    benchmark:
        f"{BENCH}/ch6_expert_demo/expert_demo.tsv"
    conda:
        REAP_ENV
    threads: 1
    resources:
        mem_mb=1000,
    shell:
        "reap ch6-expert-demo --seed {params.seed} --out {output} > {log} 2>&1"


rule ch6_detection_data:
    output:
        CH6_DETECTION,
    params:
        seed=CH6["data"]["detection_seed"],
        images=CH6["data"]["detection_images"],
    log:
        f"{LOGS}/ch6_detection_data/detection.log",
    benchmark:
        f"{BENCH}/ch6_detection_data/detection.tsv"
    conda:
        REAP_ENV
    threads: 1
    resources:
        mem_mb=2000,
    shell:
        "reap ch6-detection-data --seed {params.seed} --images {params.images} --out {output} > {log} 2>&1"
