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
