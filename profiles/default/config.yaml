# The default workflow profile: Snakemake reads it for every run in this directory (it looks
# for profiles/default beside the Snakefile; a plain run prints "Using workflow specific
# profile profiles/default"). --workflow-profile profiles/slurm replaces it on a cluster.
cores: all
# A job killed mid-way (Ctrl-C twice, SIGKILL, a lost node) leaves outputs Snakemake marks
# incomplete; with this, the same command reruns those jobs instead of stopping.  reap writes
# every output atomically (reap.core.io), so an incomplete mark never hides a half-written file.
rerun-incomplete: true
printshellcmds: true
keep-going: false
show-failed-logs: true
