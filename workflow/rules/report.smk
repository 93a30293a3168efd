# The findings (each thesis claim tested on the evaluations) and the report: every
# chapter's tables and figures, run times and provenance in one page, opening with them.


localrules:
    findings,
    glance,
    report,
    table_provenance,


rule table_provenance:
    input:
        lambda wc: TABLE_EVALS[(wc.chapter, wc.table)],
    output:
        f"{RESULTS}/{{chapter}}/{{table}}.provenance.json",
    log:
        f"{LOGS}/table_provenance/{{chapter}}-{{table}}.log",
    wildcard_constraints:
        chapter=r"ch\d+[a-z]?",
        table=r"table_[0-9_]+",
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=500,
    params:
        code=lambda wc: code_hash(wc.chapter),  # a code edit reruns this, not the training
    shell:
        "reap provenance --chapter {wildcards.chapter} --table {wildcards.table}"
        " --evals {input} --out {output} > {log} 2>&1"


# Chapter 6's failure causes are read against the grasp envelope of the same run, when
# chapter 6 is part of it.
rule findings:
    input:
        evals=CH4_EVALS + CH5_EVALS + CH6_EVALS + CH7A_EVALS + CH7B_EVALS,
        ch6_envelope=CH6_ENVELOPE[2] if CH6_EVALS else [],
    output:
        json=FINDINGS[0],
        md=report(FINDINGS[1], caption="../report/findings.rst", category="Findings"),
    log:
        f"{LOGS}/findings/findings.log",
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=500,
    params:
        ch6_envelope=lambda wc, input: f"--ch6-envelope {input.ch6_envelope}" if input.ch6_envelope else "",
    shell:
        "reap findings --evals {input.evals} {params.ch6_envelope} --out-json {output.json}"
        " --out-md {output.md} > {log} 2>&1"


# README's "Results at a glance" block, from this run's findings (reap.core.glance).
rule glance:
    input:
        FINDINGS[0],
    output:
        GLANCE,
    log:
        f"{LOGS}/glance/glance.log",
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=500,
    shell:
        "reap glance --findings {input} --out {output} > {log} 2>&1"


rule report:
    input:
        FINDINGS[1],
        TABLE_PROVENANCE,
        CH4_TABLES,
        CH4_FIGURES,
        CH4_PRETRAINING_FIGURE,
        CH4_TUNE_SUMMARIES,
        CH4_BENCHMARKS,
        CH5_TABLES,
        CH5_FIGURES,
        CH5_TUNE_SUMMARIES,
        CH5_BENCHMARKS,
        CH6_TABLES,
        CH6_FIGURE_FILES,
        CH6_TUNE_SUMMARIES,
        CH6_BENCHMARKS,
        CH7A_TABLES,
        CH7A_FIGURES,
        CH7A_TUNE_SUMMARIES,
        CH7A_BENCHMARKS,
        CH7B_TABLES,
        CH7B_FIGURES,
        CH7B_BENCHMARKS,
        CONFIG_FILES,
    output:
        REPORT,
    log:
        f"{LOGS}/report/report.log",
    conda:
        REAP_ENV
    threads: 1
    resources:
        **CPU_JOB,
        mem_mb=500,
    params:
        code=lambda wc: {ch: code_hash(ch) for ch, _ in TABLE_EVALS},  # its staleness flags
    shell:
        "reap report --out {output} --inputs {input} > {log} 2>&1"
