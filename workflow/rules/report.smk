# The findings (each thesis claim tested on the evaluations) and the report: every
# chapter's tables and figures, run times and provenance in one page, opening with them.


localrules:
    findings,
    report,


rule findings:
    input:
        CH4_EVALS + CH5_EVALS + CH6_EVALS,
    output:
        json=FINDINGS[0],
        md=report(FINDINGS[1], caption="../report/findings.rst", category="Findings"),
    log:
        f"{LOGS}/findings/findings.log",
    conda:
        REAP_ENV
    threads: 1
    resources:
        mem_mb=500,
    shell:
        "reap findings --evals {input} --out-json {output.json} --out-md {output.md} > {log} 2>&1"


rule report:
    input:
        FINDINGS[1],
        CH4_TABLES,
        CH4_FIGURES,
        CH4_TUNE_SUMMARIES,
        CH4_BENCHMARKS,
        CH5_TABLES,
        CH5_FIGURES,
        CH5_TUNE_SUMMARIES,
        CH5_BENCHMARKS,
        CH6_TABLES,
        CH6_FIGURES,
        CH6_TUNE_SUMMARIES,
        CH6_BENCHMARKS,
        CONFIG_FILES,
    output:
        REPORT,
    log:
        f"{LOGS}/report/report.log",
    conda:
        REAP_ENV
    threads: 1
    resources:
        mem_mb=500,
    shell:
        "reap report --out {output} --inputs {input} > {log} 2>&1"
