# Evaluation in rounds (reap.core.rounds): every model runs its chapter's fixed rounds; after
# the last of them, and after every later round up to the cap, the `decide_round` checkpoint reads
# the chapter's findings on the scenes run so far and names the variants whose findings are
# still open: only their next round is scheduled.  A model's eval.json merges the rounds it
# ran (rules/chN.smk: chN_eval).  Paths and plans: rules/common.smk; the reading: `reap decide`.


localrules:
    decide,
    decide_round,


# `snakemake decide`: every evaluation round each chapter's findings ask for, then the findings.
rule decide:
    input:
        FINDINGS,


checkpoint decide_round:
    input:
        unpack(decide_inputs),
    output:
        f"{RESULTS}/{{chapter}}/decide/round{{round}}.json",
    log:
        f"{LOGS}/decide/{{chapter}}-round{{round}}.log",
    wildcard_constraints:
        chapter="|".join(ROUND_PLANS),
        round=r"\d+",
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=500,
    params:
        plan=lambda wc: plan_json(wc.chapter),
        previous=lambda wc, input: f"--previous {input.previous}" if input.previous else "",
    shell:
        "reap decide --chapter {wildcards.chapter} --round {wildcards.round} --plan {params.plan:q}"
        " --rounds {input.rounds} {params.previous} --out {output} > {log} 2>&1"
