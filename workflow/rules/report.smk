# Tables, figures and the report. Plotting is kept apart from computing, so restyling a
# figure or a table reruns no training or evaluation.


localrules:
    ch4_table,
    ch4_figure,
    report,


rule ch4_table:
    input:
        CH4_EVALS,
    output:
        csv=CH4_TABLES[0],
        md=CH4_TABLES[1],
    log:
        f"{LOGS}/ch4_table/table_4_2.log",
    conda:
        REAP_ENV
    threads: 1
    resources:
        mem_mb=500,
    shell:
        "reap ch4-table --evals {input} --out-csv {output.csv} --out-md {output.md} > {log} 2>&1"


rule ch4_figure:
    input:
        agent=f"{RESULTS}/ch4/{CH4_FIGURE_VARIANT}/seed{CH4_FIGURE_SEED}/trace.npz",
        expert=f"{RESULTS}/ch4/expert_trace/{CH4_FIGURE_RANDOMISATION}.npz",
    output:
        png=CH4_FIGURES[0],
        pdf=CH4_FIGURES[1],
    log:
        f"{LOGS}/ch4_figure/fig_4_5.log",
    conda:
        REAP_ENV
    threads: 1
    resources:
        mem_mb=500,
    shell:
        "reap ch4-figure --agent {input.agent} --expert {input.expert}"
        " --out-png {output.png} --out-pdf {output.pdf} > {log} 2>&1"


rule report:
    input:
        CH4_TABLES,
        CH4_FIGURES,
        CH4_TUNE_SUMMARIES,
        CH4_BENCHMARKS,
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
