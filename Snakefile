# reap: reproduce the thesis's tables and figures.  See README.md.
#   snakemake --cores all                              default profile
#   snakemake --configfile config/smoke.yaml           tiny sizes, minutes
#   snakemake --configfile config/paper.yaml           thesis scale

from snakemake.utils import min_version

min_version("9.0")


configfile: "config/config.yaml"


include: "workflow/rules/common.smk"
include: "workflow/rules/rounds.smk"
include: "workflow/rules/ch4.smk"
include: "workflow/rules/ch5.smk"
include: "workflow/rules/ch6.smk"
include: "workflow/rules/ch7a.smk"
include: "workflow/rules/ch7b.smk"
include: "workflow/rules/report.smk"
include: "workflow/rules/bundle.smk"


rule all:
    default_target: True
    input:
        CH4_TABLES,
        CH4_FIGURES,
        CH4_PRETRAINING_FIGURE,
        CH5_TABLES,
        CH5_FIGURES,
        CH6_TABLES,
        CH6_FIGURE_FILES,
        CH6_DIAGNOSES,
        CH7A_TABLES,
        CH7A_FIGURES,
        CH7B_TABLES,
        CH7B_FIGURES,
        FINDINGS,
        GLANCE,
        TABLE_PROVENANCE,
        REPORT,
        BUNDLE_VERIFICATIONS if BUNDLE["enabled"] else [],
        CHECKPOINTS,  # rebuilt if lost, even when their evaluations exist (rules/common.smk)
