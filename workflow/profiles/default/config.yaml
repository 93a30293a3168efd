# Used automatically by `snakemake` (no --profile needed).
cores: all
rerun-incomplete: true
printshellcmds: true
keep-going: false
show-failed-logs: true
