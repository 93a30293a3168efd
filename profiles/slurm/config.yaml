# SLURM through Snakemake's own executor (snakemake-executor-plugin-slurm, in
# environment.lock). The workflow is unchanged; only where its jobs run changes:
#   snakemake --workflow-profile profiles/slurm --configfile config/paper.yaml
#
# Partition and account come from the config (cluster.partition, cluster.account,
# cluster.gpu_partition), so they travel with the profile of sizes you run; GPU requests
# come from `device: cuda` (README, "Running on a cluster").
executor: slurm
jobs: 100                 # SLURM jobs queued or running at once
latency-wait: 120         # seconds a shared filesystem may take to show a job's outputs
rerun-incomplete: true
printshellcmds: true
keep-going: true          # one failed seed does not stop the other variants
show-failed-logs: true
retries: 1                # a job lost with its node is submitted once more

# Runtime limits (minutes) at the paper profile's sizes; memory (mem_mb) and CPUs
# (threads -> --cpus-per-task) are the rules' own.
default-resources:
  runtime: 60
set-resources:
  ch4_train: {runtime: 720}
  ch4_tune: {runtime: 1440}
  ch4_tune_worker: {runtime: 1440}
  ch4_evaluate: {runtime: 240}
  ch4_evaluate_round: {runtime: 240}  # a later round of the evaluation (rules/rounds.smk)
  ch4_probe: {runtime: 480}   # trains stages 1-2 again: about half of ch4_train's epochs
  ch5_generate: {runtime: 240}
  ch5_train: {runtime: 1440}
  ch5_tune: {runtime: 2880}
  ch5_tune_worker: {runtime: 2880}
  ch5_evaluate: {runtime: 480}
  ch5_evaluate_round: {runtime: 480}  # a later round of the evaluation (rules/rounds.smk)
  ch6_spiral: {runtime: 240}
  ch6_train: {runtime: 720}
  ch6_train_detector: {runtime: 720}
  ch6_tune: {runtime: 1440}
  ch6_tune_worker: {runtime: 1440}
  ch6_evaluate: {runtime: 240}
  ch6_evaluate_round: {runtime: 240}  # a later round of the evaluation (rules/rounds.smk)
  ch6_evaluate_baseline: {runtime: 240}
  ch6_envelope: {runtime: 240}
  ch7a_source: {runtime: 480}
  ch7a_obs: {runtime: 240}
  ch7a_train: {runtime: 1440}
  ch7a_tune: {runtime: 2880}
  ch7a_tune_worker: {runtime: 2880}
  ch7a_evaluate: {runtime: 480}
  ch7a_evaluate_round: {runtime: 480}  # a later round of the evaluation (rules/rounds.smk)
  ch7b_shard: {runtime: 240}
  ch7b_train: {runtime: 720}
  ch7b_evaluate: {runtime: 240}
  ch7b_evaluate_round: {runtime: 240}  # a later round of the evaluation (rules/rounds.smk)
  bundle_export: {runtime: 30}
  bundle_verify: {runtime: 60}

# Many short jobs of one kind go to SLURM together: data shards by the handful, so a
# paper-scale run does not put hundreds of minute-long jobs in the queue. Tables,
# figures, findings and the report are local rules (they run where snakemake runs).
groups:
  ch4_generate: ch4_data
  ch5_generate: ch5_data
  ch6_spiral: ch6_data
  ch7b_shard: ch7b_data
  ch5_expert_trace: traces
  ch4_expert_trace: traces
group-components:
  ch4_data: 4
  ch5_data: 2
  ch6_data: 2
  ch7b_data: 4
  traces: 2
