# The report: every chapter's tables and figures, run times and provenance in one page.


localrules:
    report,


rule report:
    input:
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
