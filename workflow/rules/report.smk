# Tables, figures and the report. Plotting is kept apart from computing, so restyling a
# figure or a table reruns no training or evaluation.


localrules:
    ch4_table,
    ch4_figure,
    ch5_table,
    ch5_figures,
    ch6_table,
    ch6_figures,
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


rule ch5_table:
    input:
        CH5_EVALS + [CH5_EXPERT_EVAL],
    output:
        csv=CH5_TABLES[0],
        md=CH5_TABLES[1],
    log:
        f"{LOGS}/ch5_table/table_5_1.log",
    conda:
        REAP_ENV
    threads: 1
    resources:
        mem_mb=500,
    shell:
        "reap ch5-table --evals {input} --out-csv {output.csv} --out-md {output.md} > {log} 2>&1"


rule ch5_figures:
    input:
        evals=CH5_EVALS,
        agent=ch5_run_file(CH5["figure"]["variant"], "trace.npz"),
        expert=CH5_EXPERT_TRACE,
        vq=ch5_run_file(CH5["figure"]["vq_variant"], "embeddings.npz"),
        plain=ch5_run_file(CH5["figure"]["plain_variant"], "embeddings.npz"),
    output:
        CH5_FIGURES,
    params:
        out_dir=lambda wc, output: os.path.dirname(output[0]),
    log:
        f"{LOGS}/ch5_figures/figures.log",
    conda:
        REAP_ENV
    threads: 1
    resources:
        mem_mb=1000,
    shell:
        "reap ch5-figures --evals {input.evals} --agent-trace {input.agent}"
        " --expert-trace {input.expert} --embeddings-vq {input.vq}"
        " --embeddings-plain {input.plain} --out-dir {params.out_dir} > {log} 2>&1"


rule ch6_table:
    input:
        CH6_EVALS,
    output:
        csv=CH6_TABLES[0],
        md=CH6_TABLES[1],
        causes=CH6_TABLES[2],
    log:
        f"{LOGS}/ch6_table/table_6_2.log",
    conda:
        REAP_ENV
    threads: 1
    resources:
        mem_mb=500,
    shell:
        "reap ch6-table --evals {input} --out-csv {output.csv} --out-md {output.md}"
        " --out-causes {output.causes} > {log} 2>&1"


rule ch6_figures:
    input:
        offline=[ch6_figure_file(a, "offline.npz") for a in CH6_LEARNED],
        agent=ch6_figure_file(CH6["figure"]["approach"], "trace.npz"),
        embeddings=[ch6_figure_file(a, "embeddings.npz") for a in CH6_LEARNED],
    output:
        CH6_FIGURES,
    params:
        agent=CH6["figure"]["approach"],
        out_dir=lambda wc, output: os.path.dirname(output[0]),
    log:
        f"{LOGS}/ch6_figures/figures.log",
    conda:
        REAP_ENV
    threads: 1
    resources:
        mem_mb=1000,
    shell:
        "reap ch6-figures --offline {input.offline} --agent-trace {input.agent} --agent {params.agent}"
        " --embeddings {input.embeddings} --out-dir {params.out_dir} > {log} 2>&1"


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
