# Config validation and the helpers that turn the config into paths and parameters, one
# section per chapter; the rules themselves are in rules/chN.smk.
# Everything a rule computes lives in the reap package; these are path wiring only.

import json
import os
import re
import sys
from pathlib import Path

sys.path.insert(0, str(Path(workflow.basedir) / "src"))

from snakemake.exceptions import WorkflowError  # noqa: E402

from reap.ch4.config import (  # noqa: E402
    ch4_datasets,
    ch4_probe_datasets,
    ch4_shard_episodes,
    ch4_shard_seed,
    ch4_tune_settings,
    ch4_tune_spec,
    ch4_variant_spec,
)
from reap.ch5.config import (  # noqa: E402
    ch5_scaling_spec,
    ch5_shard_seed,
    ch5_tune_settings,
    ch5_tune_spec,
    ch5_tuned_variants,
    ch5_variant_spec,
)
from reap.ch6.config import (  # noqa: E402
    CH6_APPROACHES,
    CH6_LEARNED,
    ch6_approach_spec,
    ch6_shard_spirals,
    ch6_tune_settings,
    ch6_tune_spec,
    ch6_tuned_approaches,
)
from reap.ch7a.config import (  # noqa: E402
    ch7a_expected_sha256,
    ch7a_figure_stems,
    ch7a_figure_trace,
    ch7a_pipeline_spec,
    ch7a_pipelines,
    ch7a_tasks,
    ch7a_tune_settings,
    ch7a_tune_spec,
    ch7a_tuned_pipelines,
)
from reap.bundle.config import bundle_policies  # noqa: E402
from reap.ch7b.config import (  # noqa: E402
    ch7b_pipeline_spec,
    ch7b_runs,
    ch7b_scene,
    ch7b_shard_seed,
    ch7b_slot_figure_runs,
    ch7b_tracker,
)
from reap.chapters import load_and_validate  # noqa: E402
from reap.core.provenance import code_hash  # noqa: E402
from reap.core.config import ConfigError, split_evenly  # noqa: E402

try:
    config = load_and_validate(config, Path(workflow.basedir) / "workflow/schemas/config.schema.yaml")
except ConfigError as err:
    raise WorkflowError(str(err)) from None


def reported(path, chapter):
    """`path` marked for `snakemake --report`: captioned from workflow/report/<stem>.rst and
    filed under its chapter (tables and figures apart)."""
    stem = Path(path).stem
    kind = "Tables" if stem.startswith("table") or Path(path).suffix == ".csv" else "Figures"
    caption = Path(workflow.basedir) / "workflow" / "report" / f"{stem}.rst"
    if not caption.is_file():  # else only `snakemake --report`, after the whole run, finds out
        raise WorkflowError(f"{path} is reported but its caption {caption} does not exist")
    return report(path, caption=str(caption), category=f"Chapter {chapter}", subcategory=kind)


# Jobs inherit this; a MLFLOW_TRACKING_URI already in the environment wins.
if config["mlflow"]["tracking_uri"]:
    os.environ.setdefault("MLFLOW_TRACKING_URI", config["mlflow"]["tracking_uri"])

# Where every job's models run (reap.core.device): a place, not a result, so changing it
# reruns nothing.
os.environ.update({"REAP_DEVICE": config["device"]})

# Software of every rule: the active venv, or with `--sdm conda` a conda env that installs
# environment.lock (see workflow/envs/reap.post-deploy.sh).
REAP_ENV = "../envs/reap.yaml"

# ---------------------------------------------------------------- SLURM resources ----
# What every job asks of SLURM beyond its threads and mem_mb (profiles/slurm;
# a local run ignores these): the partition and account of config `cluster`, and one GPU
# for the jobs that train, tune or evaluate a model when `device: cuda`.
CLUSTER = config["cluster"]


def slurm_placement(partition):
    return {
        key: value for key, value in (("slurm_partition", partition), ("slurm_account", CLUSTER["account"])) if value
    }


CPU_JOB = slurm_placement(CLUSTER["partition"])
MODEL_JOB = (
    {**slurm_placement(CLUSTER["gpu_partition"] or CLUSTER["partition"]), "gpu": 1}
    if config["device"] == "cuda"
    else CPU_JOB
)

RESULTS = "results"
LOGS = f"{RESULTS}/logs"
BENCH = f"{RESULTS}/benchmarks"
SEEDS = [int(s) for s in config["seeds"]]

# ---------------------------------------------------------------- chapter 4 --------
CH4 = config["ch4"]
CH4_VARIANTS = list(CH4["variants"])
CH4_SHARDS = list(range(CH4["data"]["shards"]))


wildcard_constraints:
    variant="|".join(re.escape(v) for v in CH4_VARIANTS),
    seed=r"\d+",
    worker=r"\d+",
    shard=r"\d+",
    kind="expert|random",
    randomisation="partial|full",


def ch4_shards(randomisation, kind):
    return expand(f"{RESULTS}/ch4/data/{randomisation}/{kind}/shard{{shard}}.hdf5", shard=CH4_SHARDS)


def ch4_train_data(kind):
    """Input function: the shards one variant trains on (no random data for expert_only)."""

    def inputs(wildcards):
        entry = CH4["variants"][wildcards.variant]
        if kind == "random" and entry["approach"] != "random_expert":
            return []
        return ch4_shards(entry["randomisation"], kind)

    return inputs


def ch4_spec_json(wildcards):
    """The variant's full training spec; a param, so editing it reruns that variant only."""
    return json.dumps(ch4_variant_spec(config, wildcards.variant), sort_keys=True)


# ---------------------------------------------------------------- tuning -----------
TUNE = config["tune"]

# Where the Optuna studies live, handed to every job as REAP_TUNE_STORAGE (read by
# reap.core.tune.stage.tune_storage) rather than as a param: moving the storage reruns
# nothing, and a password in its URL stays out of the printed commands and Snakemake's
# records. null: each job's results/optuna.db.
if TUNE["storage"]:
    os.environ.update({"REAP_TUNE_STORAGE": TUNE["storage"]})
else:
    os.environ.pop("REAP_TUNE_STORAGE", None)


def tune_settings_json(settings):
    """A chapter's tune settings as its tune jobs' param, the storage left out: null, as
    the profiles have always had it, so the jobs read REAP_TUNE_STORAGE and the tune jobs
    of results made with a null storage stay up to date."""
    return json.dumps({**settings, "storage": None}, sort_keys=True)


TUNE_WORKERS = int(TUNE["workers"])


def tune_worker_files(study_dir):
    """Input of a study's tune job: the marker of each of its tune.workers worker jobs
    (none with one worker: the tune job then runs every trial itself)."""
    if TUNE_WORKERS < 2:
        return []
    return [f"{RESULTS}/{study_dir}/tune/worker{w}.json" for w in range(TUNE_WORKERS)]


def tune_study_role(wildcards, output):
    """A study's tune job writes tuned.yaml, summary.json and the history plot."""
    return f"--out {output.tuned} --summary-dir {os.path.dirname(output.summary)}"


def tune_worker_role(wildcards, output):
    """A worker job runs trials and writes its marker only."""
    return f"--worker-out {output[0]}"


def tuned_input(chapter, wildcard, tuned):
    """Input function: tuned.yaml of the job's variant if it is in `tuned` (it has a study);
    nothing, and so no tune job, otherwise."""

    def inputs(wildcards):
        name = getattr(wildcards, wildcard)
        return [f"{RESULTS}/{chapter}/{name}/tuned.yaml"] if name in tuned else []

    return inputs


def tuned_flag(wildcards, input):
    """`--tuned <file>` for a training job whose tuned input exists, else nothing."""
    return f"--tuned {input.tuned}" if input.tuned else ""


CH4_TUNED = CH4_VARIANTS if TUNE["enabled"] else []


def ch4_tune_spec_json(wildcards):
    return json.dumps(ch4_tune_spec(config, wildcards.variant), sort_keys=True)


CH4_TUNE_SPACE_JSON = json.dumps(TUNE["ch4"]["space"], sort_keys=True)
CH4_TUNE_SETTINGS_JSON = tune_settings_json(ch4_tune_settings(config))


def ch4_randomisation(wildcards):
    return CH4["variants"][wildcards.variant]["randomisation"]


def ch4_runs(pattern):
    """`pattern` with {variant} and {seed} expanded over every variant and seed."""
    return expand(pattern, variant=CH4_VARIANTS, seed=SEEDS)


CH4_EVALS = ch4_runs(f"{RESULTS}/ch4/{{variant}}/seed{{seed}}/eval.json")
CH4_TABLES = [f"{RESULTS}/ch4/table_4_2.csv", f"{RESULTS}/ch4/table_4_2.md"]
CH4_FIGURES = [f"{RESULTS}/ch4/fig_4_5.png", f"{RESULTS}/ch4/fig_4_5.pdf"]
CH4_FIGURE_VARIANT = CH4["figure"]["variant"]
CH4_FIGURE_SEED = CH4["figure"]["seed"]
CH4_FIGURE_RANDOMISATION = CH4["variants"][CH4_FIGURE_VARIANT]["randomisation"]

# The pre-training probe (rules/ch4.smk): one training seed of the variants named, and the figure
# that reads their probes beside every seed's evaluation.
CH4_PROBE_SEED = CH4["probe"]["seed"]
CH4_PROBES = expand(f"{RESULTS}/ch4/{{variant}}/seed{CH4_PROBE_SEED}/probe.json", variant=CH4["probe"]["variants"])
CH4_PROBE_EVALS = expand(
    f"{RESULTS}/ch4/{{variant}}/seed{{seed}}/eval.json", variant=CH4["probe"]["variants"], seed=SEEDS
)
CH4_PRETRAINING_FIGURE = [f"{RESULTS}/ch4/fig_4_pretraining.png", f"{RESULTS}/ch4/fig_4_pretraining.pdf"]


def ch4_probe_random_data(wildcards):
    """Input function: the random trajectories of the variant's randomisation, for every variant:
    an expert_only variant trains on none, but its coverage is measured against them."""
    return ch4_shards(CH4["variants"][wildcards.variant]["randomisation"], "random")


# Run times of every job, gathered into the report.
CH4_BENCHMARKS = (
    [f"{BENCH}/ch4_generate/{r}-{k}-shard{s}.tsv" for r, k in ch4_datasets(config) for s in CH4_SHARDS]
    + ch4_runs(f"{BENCH}/ch4_train/{{variant}}-seed{{seed}}.tsv")
    + ch4_runs(f"{BENCH}/ch4_evaluate/{{variant}}-seed{{seed}}-round0.tsv")
    + [f"{BENCH}/ch4_expert_trace/{CH4_FIGURE_RANDOMISATION}.tsv"]
    + [f"{BENCH}/ch4_generate/{r}-{k}-shard{s}.tsv" for r, k in ch4_probe_datasets(config) for s in CH4_SHARDS]
    + expand(f"{BENCH}/ch4_probe/{{variant}}-seed{CH4_PROBE_SEED}.tsv", variant=CH4["probe"]["variants"])
)

CH4_TUNE_SUMMARIES = expand(f"{RESULTS}/ch4/{{variant}}/tune/summary.json", variant=CH4_TUNED)
CH4_BENCHMARKS += expand(f"{BENCH}/ch4_tune/{{variant}}.tsv", variant=CH4_TUNED)

# ---------------------------------------------------------------- chapter 5 --------
CH5 = config["ch5"]
CH5_ARCHS = list(CH5["variants"])  # {arch}: one row of Table 5.1
CH5_SHARDS = expand(f"{RESULTS}/ch5/data/shard{{shard}}.hdf5", shard=range(CH5["data"]["shards"]))
CH5_TUNED = ch5_tuned_variants(config)


wildcard_constraints:
    arch="|".join(re.escape(v) for v in CH5_ARCHS),
    demos=r"\d+",


def ch5_spec_json(wildcards):
    return json.dumps(ch5_variant_spec(config, wildcards.arch), sort_keys=True)


def ch5_tune_spec_json(wildcards):
    return json.dumps(ch5_tune_spec(config, wildcards.arch), sort_keys=True)


def ch5_tune_space_json(wildcards):
    return json.dumps(TUNE["ch5"]["space"][wildcards.arch], sort_keys=True)


CH5_TUNE_SETTINGS_JSON = tune_settings_json(ch5_tune_settings(config))


def ch5_runs(pattern):
    return expand(pattern, arch=CH5_ARCHS, seed=SEEDS)


def ch5_run_file(arch, name):
    return f"{RESULTS}/ch5/{arch}/seed{CH5['figure']['seed']}/{name}"


CH5_EVALS = ch5_runs(f"{RESULTS}/ch5/{{arch}}/seed{{seed}}/eval.json")
CH5_TABLES = [f"{RESULTS}/ch5/table_5_1.csv", f"{RESULTS}/ch5/table_5_1.md"]
CH5_FIGURES = [f"{RESULTS}/ch5/fig_5_{n}.{ext}" for n in (7, 8, 9) for ext in ("png", "pdf")]
CH5_EXPERT_TRACE = f"{RESULTS}/ch5/expert_trace/trial0.npz"
CH5_EXPERT_EVAL = f"{RESULTS}/ch5/expert_trace/eval.json"

# The data-scaling study (its own target, not in `all`): its own shards, the first N
# demonstrations of them per model.
SCALING = CH5["scaling"]
CH5_SCALING_SHARDS = expand(f"{RESULTS}/ch5/scaling/data/shard{{shard}}.hdf5", shard=range(SCALING["shards"]))
CH5_SCALING_EVALS = expand(
    f"{RESULTS}/ch5/scaling/{{arch}}/n{{demos}}/seed{{seed}}/eval.json",
    arch=SCALING["variants"],
    demos=SCALING["demonstrations"],
    seed=SEEDS,
)
CH5_SCALING_OUTPUTS = [f"{RESULTS}/ch5/fig_5_scaling.{ext}" for ext in ("png", "pdf")] + [f"{RESULTS}/ch5/scaling.csv"]


def ch5_scaling_spec_json(wildcards):
    return json.dumps(ch5_scaling_spec(config, wildcards.arch, int(wildcards.demos)), sort_keys=True)


CH5_TUNE_SUMMARIES = expand(f"{RESULTS}/ch5/{{arch}}/tune/summary.json", arch=CH5_TUNED)
CH5_BENCHMARKS = (
    expand(f"{BENCH}/ch5_generate/shard{{shard}}.tsv", shard=range(CH5["data"]["shards"]))
    + ch5_runs(f"{BENCH}/ch5_train/{{arch}}-seed{{seed}}.tsv")
    + ch5_runs(f"{BENCH}/ch5_evaluate/{{arch}}-seed{{seed}}-round0.tsv")
    + [f"{BENCH}/ch5_expert_trace/trial0.tsv"]
    + expand(f"{BENCH}/ch5_tune/{{arch}}.tsv", arch=CH5_TUNED)
)

# ---------------------------------------------------------------- chapter 6 --------
CH6 = config["ch6"]
CH6_DATA = f"{RESULTS}/ch6/data"
CH6_SPIRALS = expand(f"{CH6_DATA}/spirals{{shard}}.hdf5", shard=range(CH6["data"]["shards"]))
CH6_DEMO = f"{CH6_DATA}/expert_demo.hdf5"
CH6_DETECTION = f"{CH6_DATA}/detection.hdf5"
CH6_TUNED = ch6_tuned_approaches(config)


wildcard_constraints:
    approach="|".join(re.escape(a) for a in CH6_APPROACHES),  # {approach}: a row of Table 6.2
    learner="|".join(re.escape(a) for a in CH6_LEARNED),  # {learner}: one trained on the spirals


def ch6_spec_json(name):
    return json.dumps(ch6_approach_spec(config, name), sort_keys=True)


CH6_TUNE_SETTINGS_JSON = tune_settings_json(ch6_tune_settings(config))


def ch6_runs(pattern, approaches=CH6_APPROACHES):
    return expand(pattern, approach=approaches, seed=SEEDS)


def ch6_figure_file(approach, name):
    return f"{RESULTS}/ch6/{approach}/seed{CH6['figure']['seed']}/{name}"


CH6_EVALS = ch6_runs(f"{RESULTS}/ch6/{{approach}}/seed{{seed}}/eval.json")
# image-free rows of Table 6.2, deterministic: one evaluation each
CH6_BASELINE_EVALS = [f"{RESULTS}/ch6/baselines/{b}/eval.json" for b in CH6["baselines"]]
CH6_ENVELOPE = [f"{RESULTS}/ch6/fig_6_envelope.{ext}" for ext in ("png", "pdf")] + [f"{RESULTS}/ch6/envelope.json"]
CH6_TABLES = [f"{RESULTS}/ch6/table_6_2.csv", f"{RESULTS}/ch6/table_6_2.md", f"{RESULTS}/ch6/table_6_2_causes.csv"]
CH6_FIGURES = [f"{RESULTS}/ch6/fig_6_{n}.{ext}" for n in (8, 9, 10) for ext in ("png", "pdf")]
# Where the height prediction goes wrong, offline and closed loop (reap.ch6.diagnose).
CH6_DIAGNOSES = ch6_runs(f"{RESULTS}/ch6/{{approach}}/seed{{seed}}/diagnosis.json", CH6_LEARNED)
CH6_DIAGNOSIS_FIGURE = [f"{RESULTS}/ch6/fig_6_diagnosis.{ext}" for ext in ("png", "pdf")]
# every figure of the chapter, the envelope and the diagnosis among them
CH6_FIGURE_FILES = CH6_FIGURES + CH6_ENVELOPE + CH6_DIAGNOSIS_FIGURE
CH6_TUNE_SUMMARIES = expand(f"{RESULTS}/ch6/{{learner}}/tune/summary.json", learner=CH6_TUNED)
CH6_BENCHMARKS = (
    expand(f"{BENCH}/ch6_spiral/spirals{{shard}}.tsv", shard=range(CH6["data"]["shards"]))
    + [f"{BENCH}/ch6_expert_demo/expert_demo.tsv", f"{BENCH}/ch6_detection_data/detection.tsv"]
    + expand(f"{BENCH}/ch6_train/{{learner}}-seed{{seed}}.tsv", learner=CH6_LEARNED, seed=SEEDS)
    + expand(f"{BENCH}/ch6_train_detector/seed{{seed}}.tsv", seed=SEEDS)
    + ch6_runs(f"{BENCH}/ch6_evaluate/{{approach}}-seed{{seed}}-round0.tsv")
    + [f"{BENCH}/ch6_evaluate_baseline/{b}.tsv" for b in CH6["baselines"]]
    + [f"{BENCH}/ch6_envelope/envelope.tsv"]
    + expand(f"{BENCH}/ch6_tune/{{learner}}.tsv", learner=CH6_TUNED)
)

# ---------------------------------------------------------------- chapter 7a -------
CH7A = config["ch7a"]
CH7A_DATA = f"{RESULTS}/ch7a/data"
CH7A_TASKS = ch7a_tasks(config)
CH7A_PIPELINES = ch7a_pipelines(config)


wildcard_constraints:
    task="|".join(re.escape(t) for t in CH7A_TASKS),  # {task}: a robomimic task of Table 7.1
    pipeline="|".join(re.escape(p) for p in CH7A_PIPELINES),  # {pipeline}: a row of Table 7.1


def ch7a_spec_json(wildcards):
    return json.dumps(ch7a_pipeline_spec(config, wildcards.pipeline), sort_keys=True)


CH7A_TUNED = ch7a_tuned_pipelines(config)


def ch7a_tune_spec_json(wildcards):
    return json.dumps(ch7a_tune_spec(config, wildcards.pipeline), sort_keys=True)


def ch7a_tune_space_json(wildcards):
    return json.dumps(TUNE["ch7a"]["space"][wildcards.pipeline], sort_keys=True)


CH7A_TUNE_SETTINGS_JSON = tune_settings_json(ch7a_tune_settings(config))


def ch7a_tuned_input(wildcards):
    """The task's tuned.yaml of a pipeline with a study; nothing (so no tune job) otherwise."""
    if wildcards.pipeline not in CH7A_TUNED:
        return []
    return [f"{RESULTS}/ch7a/{wildcards.task}/{wildcards.pipeline}/tuned.yaml"]


CH7A_OBS = expand(f"{CH7A_DATA}/{{task}}/obs.hdf5", task=CH7A_TASKS)
CH7A_MODELS = expand(
    f"{RESULTS}/ch7a/{{task}}/{{pipeline}}/seed{{seed}}/model.pt",
    task=CH7A_TASKS,
    pipeline=CH7A_PIPELINES,
    seed=SEEDS,
)
CH7A_EVALS = [m.replace("model.pt", "eval.json") for m in CH7A_MODELS]
CH7A_TABLES = [f"{RESULTS}/ch7a/table_7_1.csv", f"{RESULTS}/ch7a/table_7_1.md"]
CH7A_FIGURES = [f"{RESULTS}/ch7a/{stem}.{ext}" for stem in ch7a_figure_stems(config) for ext in ("png", "pdf")]
CH7A_FIGURE_TRACES = [ch7a_figure_trace(config, RESULTS, t) for t in CH7A_TASKS]
CH7A_BENCHMARKS = (
    expand(f"{BENCH}/ch7a_{{stage}}/{{task}}.tsv", stage=("source", "obs"), task=CH7A_TASKS)
    + expand(
        f"{BENCH}/ch7a_train/{{task}}-{{pipeline}}-seed{{seed}}.tsv",
        task=CH7A_TASKS,
        pipeline=CH7A_PIPELINES,
        seed=SEEDS,
    )
    + expand(
        f"{BENCH}/ch7a_evaluate/{{task}}-{{pipeline}}-seed{{seed}}-round0.tsv",
        task=CH7A_TASKS,
        pipeline=CH7A_PIPELINES,
        seed=SEEDS,
    )
    + expand(f"{BENCH}/ch7a_tune/{{task}}-{{pipeline}}.tsv", task=CH7A_TASKS, pipeline=CH7A_TUNED)
)
CH7A_TUNE_SUMMARIES = expand(
    f"{RESULTS}/ch7a/{{task}}/{{pipeline}}/tune/summary.json", task=CH7A_TASKS, pipeline=CH7A_TUNED
)

# ---------------------------------------------------------------- chapter 7b -------
CH7B = config["ch7b"]
CH7B_DATA = f"{RESULTS}/ch7b/data"
CH7B_RUNS = ch7b_runs(config)
CH7B_SHARD_DEMOS = split_evenly(CH7B["data"]["demos"], CH7B["data"]["shards"])
CH7B_SHARDS = [f"{CH7B_DATA}/shard{i}.hdf5" for i in range(CH7B["data"]["shards"])]
CH7B_SCENE_JSON = json.dumps(ch7b_scene(config), sort_keys=True)
CH7B_TRACKER_JSON = json.dumps(ch7b_tracker(config), sort_keys=True)


wildcard_constraints:
    gpipeline="|".join(re.escape(p) for p in CH7B["pipelines"]),  # {gpipeline}: a row of Tables 7.2/7.3
    mode="map|drawn|coords",  # {mode}: how the target pixel is given


def ch7b_spec_json(wildcards):
    return json.dumps(ch7b_pipeline_spec(config, wildcards.gpipeline, wildcards.mode), sort_keys=True)


def ch7b_run_paths(pattern):
    return [pattern.format(gpipeline=p, mode=m, seed=s) for p, m in CH7B_RUNS for s in SEEDS]


CH7B_RUN_DIR = f"{RESULTS}/ch7b/{{gpipeline}}/{{mode}}/seed{{seed}}"
CH7B_MODELS = ch7b_run_paths(f"{CH7B_RUN_DIR}/model.pt")
CH7B_EVALS = ch7b_run_paths(f"{CH7B_RUN_DIR}/eval.json")
CH7B_TRACES = ch7b_run_paths(f"{CH7B_RUN_DIR}/trace.npz")
CH7B_READOUTS = ch7b_run_paths(f"{CH7B_RUN_DIR}/readout.json")
CH7B_TABLES = [f"{RESULTS}/ch7b/table_7_2.{ext}" for ext in ("csv", "md")] + [f"{RESULTS}/ch7b/table_7_2_pairs.csv"]
# Figs 7.10-7.11: the figure's RepL pipeline and seed, trial 0, in its drawn and coords modes
# (the config check guarantees at least one).
CH7B_SLOT_RUNS = ch7b_slot_figure_runs(config, RESULTS)
CH7B_FIGURES = [
    f"{RESULTS}/ch7b/{stem}.{ext}"
    for stem in ("fig_7_5", "fig_7_drift", "fig_7_10", "fig_7_11")
    for ext in ("png", "pdf")
]
# The drift figure draws seed 0's trial 0 of every (pipeline, mode).
CH7B_DRIFT_TRACES = [f"{RESULTS}/ch7b/{p}/{m}/seed{SEEDS[0]}/trace.npz" for p, m in CH7B_RUNS]
CH7B_BENCHMARKS = [f"{BENCH}/ch7b_shard/shard{i}.tsv" for i in range(CH7B["data"]["shards"])] + [
    path
    for stage, suffix in (("train", ""), ("evaluate", "-round0"), ("readout", ""))
    for path in ch7b_run_paths(f"{BENCH}/ch7b_{stage}/{{gpipeline}}-{{mode}}-seed{{seed}}{suffix}.tsv")
]

# ---------------------------------------------------------------- bundles ----------
BUNDLE = config["bundle"]
BUNDLES = f"{RESULTS}/bundles"
BUNDLE_POLICIES = bundle_policies(config)
BUNDLE_VERIFICATIONS = [f"{BUNDLES}/{c}/{v}/seed{s}.verification.json" for c, v, s in BUNDLE_POLICIES]


def bundle_robot_inputs(wildcards):
    """What a chapter's simulated robot needs beside the model: chapter 6's gantry replays
    the expert demonstration's grasp once servoing ends, as its evaluation does."""
    return {"demo": CH6_DEMO} if wildcards.bchapter == "ch6" else {}


wildcard_constraints:
    bchapter="|".join(sorted({c for c, _, _ in BUNDLE_POLICIES}) or ["ch5"]),  # {bchapter}: a bundled chapter
    bvariant=r"[A-Za-z0-9][A-Za-z0-9_.+-]*",


# Every trained model of `all` and its training record, targets of `all` themselves: Snakemake
# treats a missing file whose consumers are up to date as a deleted intermediate and rebuilds
# nothing, so a checkpoint lost after its evaluation was written (a forced retrain killed
# mid-way: Snakemake removes a job's outputs before it runs) would stay lost.  As targets, the
# plain command retrains it (deterministically: the same weights) and reruns what depends on it.
TRAINED_MODELS = (
    ch4_runs(f"{RESULTS}/ch4/{{variant}}/seed{{seed}}/model.pt")
    + ch5_runs(f"{RESULTS}/ch5/{{arch}}/seed{{seed}}/model.pt")
    + ch6_runs(f"{RESULTS}/ch6/{{approach}}/seed{{seed}}/model.pt")
    + CH7A_MODELS
    + CH7B_MODELS
)
CHECKPOINTS = [f for model in TRAINED_MODELS for f in (model, model.replace("model.pt", "train_metrics.json"))]

# Each table's <table>.provenance.json and the evaluations behind it.  Its rule carries the
# chapter's current code hash as a param, so editing the code reruns it (and the report),
# which then flags the results made by other code instead of retraining them.
TABLE_EVALS = {
    ("ch4", "table_4_2"): CH4_EVALS,
    ("ch5", "table_5_1"): CH5_EVALS + [CH5_EXPERT_EVAL],
    ("ch6", "table_6_2"): CH6_EVALS + CH6_BASELINE_EVALS,
    ("ch7a", "table_7_1"): CH7A_EVALS,
    ("ch7b", "table_7_2"): CH7B_EVALS,
}
TABLE_PROVENANCE = [f"{RESULTS}/{ch}/{table}.provenance.json" for ch, table in TABLE_EVALS]

REPORT = f"{RESULTS}/report.md"
FINDINGS = [f"{RESULTS}/findings.json", f"{RESULTS}/findings.md"]
GLANCE = f"{RESULTS}/glance.md"
# Config files in the order they were applied (the workflow's own first), for provenance.
CONFIG_FILES = sorted(workflow.configfiles, key=lambda f: f != "config/config.yaml")

# ---------------------------------------------------------------- evaluation rounds ----
# Paths and plans of the evaluation rounds (rules/rounds.smk, reap.core.rounds): which rounds a
# model runs, which variants a round's decision reads.

from reap.chapters import ROUND_TRIALS_KEY, finding_variants  # noqa: E402
from reap.core.rounds import RoundPlan, read_decision  # noqa: E402

# Per chapter: the variants (as eval.json names them) the run builds.
BUILT_VARIANTS = {
    "ch4": CH4_VARIANTS,
    "ch5": CH5_ARCHS,
    "ch6": list(CH6_APPROACHES),
    "ch7a": [f"{t}/{p}" for t in CH7A_TASKS for p in CH7A_PIPELINES],
    "ch7b": [f"{p}/{m}" for p, m in CH7B_RUNS],
}
ROUND_PLANS = {ch: RoundPlan.from_eval(config[ch]["eval"], key) for ch, key in ROUND_TRIALS_KEY.items()}
# The variants a paired finding of the chapter compares, both built by this run: the only ones
# a round beyond the fixed ones can be for.
DECIDED_VARIANTS = {ch: finding_variants(ch, BUILT_VARIANTS[ch]) for ch in ROUND_PLANS}


def plan_json(chapter):
    return json.dumps(ROUND_PLANS[chapter].as_dict(), sort_keys=True)


def run_dir(chapter, variant, seed):
    """Where a model's files are: results/<chapter>/<variant>/seed<seed> (ch7a and ch7b
    variants are <task>/<pipeline> and <pipeline>/<mode>)."""
    return f"{RESULTS}/{chapter}/{variant}/seed{seed}"


def round_record(directory, round_index):
    return f"{directory}/rounds/round{round_index}.json"


def decision_path(chapter, round_index):
    return f"{RESULTS}/{chapter}/decide/round{round_index}.json"


def decision(chapter, round_index):
    """The decide checkpoint's output after round ``round_index`` (Snakemake runs it first)."""
    return read_decision(checkpoints.decide_round.get(chapter=chapter, round=str(round_index)).output[0])


def rounds_ran(chapter, variant):
    """The rounds a variant's models run: the fixed ones, then each one a decision asked for."""
    plan = ROUND_PLANS[chapter]
    last = plan.fixed_rounds - 1
    if variant in DECIDED_VARIANTS[chapter]:
        while plan.decided_after(last) and variant in decision(chapter, last)["next_variants"]:
            last += 1
    return list(range(last + 1))


def merged_rounds(chapter, variant_of):
    """Input function of a chapter's eval.json: the round records of the model's rounds.
    ``variant_of(wildcards)`` names the model's variant as its eval.json does."""

    def inputs(wildcards):
        variant = variant_of(wildcards)
        directory = run_dir(chapter, variant, wildcards.seed)
        return [round_record(directory, r) for r in rounds_ran(chapter, variant)]

    return inputs


def round_variants(chapter, round_index):
    """The variants whose models run round ``round_index`` and are read after it."""
    if round_index < ROUND_PLANS[chapter].fixed_rounds:
        return DECIDED_VARIANTS[chapter]
    return decision(chapter, round_index - 1)["next_variants"]


def decide_inputs(wildcards):
    chapter, r = wildcards.chapter, int(wildcards.round)
    records = [
        round_record(run_dir(chapter, v, s), k) for v in round_variants(chapter, r) for s in SEEDS for k in range(r + 1)
    ]
    first = ROUND_PLANS[chapter].fixed_rounds - 1
    return {"rounds": records, "previous": [decision_path(chapter, r - 1)] if r > first else []}


def round_args(chapter):
    """A round job's --round, --first-scene and --plan (its wildcard {round})."""
    plan = ROUND_PLANS[chapter]

    def args(wildcards):
        r = int(wildcards.get("round", 0))
        return f"--round {r} --first-scene {plan.first_scene(r)} --plan '{plan_json(chapter)}'"

    return args


def side_outputs(*names):
    """A round job's --<name> <path> for each side output the job has (round 0's trace,
    embeddings, ...; the later rounds write their record only)."""

    def flags(wildcards, output):
        return " ".join(f"--{name} {output[name]}" for name in names if name in output.keys())

    return flags
