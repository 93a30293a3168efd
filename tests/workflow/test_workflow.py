"""The Snakemake workflow: lint, dry-runs of every profile, parse-time config validation,
and the full DAG wired against a stand-in `reap` CLI (fast; no simulation or training)."""

from __future__ import annotations

import csv
import json
import os
import re
import sys
import textwrap
from pathlib import Path

import pytest
import torch
import yaml

from conftest import PROFILES, copy_workflow, job_counts, profile_config, run_snakemake

SMOKE = profile_config("smoke")
N_VARIANTS = len(SMOKE["ch4"]["variants"])  # the smoke profile's chapter-4 variants
N_SEEDS = len(SMOKE["seeds"])
# The stand-in DAG trains two seeds (the smoke profile one): every table, figure and finding
# rule is wired to aggregate over seeds.
STUB_SEEDS = 2
CH5_ARCHS = sorted(SMOKE["ch5"]["variants"])  # every encoder, bottleneck and head once (config.yaml: Table 5.1's 8)
CH5_TUNED = sorted(SMOKE["tune"]["ch5"]["space"])  # BeT's bins, as in the thesis (smoke: one of the BeT rows)
CH5_OUTPUTS = ["ch5/table_5_1.csv", "ch5/table_5_1.md"] + [
    f"ch5/fig_5_{n}.{ext}" for n in (7, 8, 9) for ext in ("png", "pdf")
]
CH6_LEARNED = ["vq-rec", "vq-norec", "cnn-c2f"]
CH6_APPROACHES = CH6_LEARNED + ["yolo-vs"]
CH6_TUNED = sorted(SMOKE["tune"]["ch6"]["space"])  # smoke: one of the learned approaches
CH7A_TUNED = sorted(SMOKE["tune"]["ch7a"]["space"])  # smoke: one of the BeT pipelines
CH6_BASELINES = ["straight-down", "cluster-centre"]  # the smoke profile's image-free rows of Table 6.2
CH6_OUTPUTS = (
    ["ch6/table_6_2.csv", "ch6/table_6_2.md", "ch6/table_6_2_causes.csv"]
    + [f"ch6/fig_6_{n}.{ext}" for n in (8, 9, 10) for ext in ("png", "pdf")]
    + ["ch6/fig_6_envelope.png", "ch6/fig_6_envelope.pdf", "ch6/envelope.json"]
    + ["ch6/fig_6_diagnosis.png", "ch6/fig_6_diagnosis.pdf"]
)
CH7A_TASKS = ["lift"]  # the smoke profile's
CH7A_PIPELINES = sorted(SMOKE["ch7a"]["pipelines"])  # each encoder and head once (config.yaml: Table 7.1's 4)
CH7A_OUTPUTS = ["ch7a/table_7_1.csv", "ch7a/table_7_1.md"] + [
    f"ch7a/fig_7_{n}.{ext}" for n in (6, 9) for ext in ("png", "pdf")
]
# the smoke profile's (pipeline, goal mode) runs
CH7B_RUNS = [
    ("DPWithoutFrames", "drawn"),
    ("DP", "map"),
    ("DP", "coords"),
    ("ModifiedDP", "drawn"),
    ("ModifiedDP", "coords"),
]
CH7B_OUTPUTS = ["ch7b/table_7_2.csv", "ch7b/table_7_2.md", "ch7b/table_7_2_pairs.csv"] + [
    f"ch7b/{stem}.{ext}" for stem in ("fig_7_5", "fig_7_drift", "fig_7_10", "fig_7_11") for ext in ("png", "pdf")
]


@pytest.fixture(scope="module")
def clean_copy(tmp_path_factory):
    """A copy of the workflow with an empty results/, so dry-runs count every job."""
    return copy_workflow(tmp_path_factory.mktemp("clean"))


def test_lint():
    result = run_snakemake("--lint")
    assert result.returncode == 0, result.stdout
    assert "good condition" in result.stdout, result.stdout


@pytest.mark.parametrize("profile", sorted(PROFILES))
def test_dry_run(profile, clean_copy):
    args = ["-n"] + ([] if profile == "default" else ["--configfile", str(PROFILES[profile])])
    result = run_snakemake(*args, cwd=clean_copy)
    assert result.returncode == 0, result.stdout
    counts = job_counts(result.stdout)
    config = profile_config(profile)
    N_SEEDS = len(config["seeds"])  # noqa: N806 - this profile's
    shards = config["ch4"]["data"]["shards"]
    assert counts["ch4_generate"] == 2 * 2 * shards  # {partial, full} x {expert, random}
    n_variants = len(config["ch4"]["variants"])
    assert counts["ch4_train"] == counts["ch4_evaluate"] == n_variants * N_SEEDS
    assert counts["ch4_tune"] == n_variants  # one study per variant
    for rule in ("ch4_expert_trace", "ch4_table", "ch4_figure", "ch4_pretraining_figure", "findings", "report", "all"):
        assert counts[rule] == 1, (rule, counts)
    assert counts["ch4_probe"] == len(config["ch4"]["probe"]["variants"])
    ch5 = config["ch5"]
    assert counts["ch5_generate"] == ch5["data"]["shards"]
    assert counts["ch5_train"] == counts["ch5_evaluate"] == len(ch5["variants"]) * N_SEEDS
    assert counts["ch5_tune"] == len(config["tune"]["ch5"]["space"])
    for rule in ("ch5_expert_trace", "ch5_table", "ch5_figures"):
        assert counts[rule] == 1, (rule, counts)
    ch6 = config["ch6"]
    assert counts["ch6_spiral"] == ch6["data"]["shards"]
    assert counts["ch6_train"] == len(CH6_LEARNED) * N_SEEDS and counts["ch6_train_detector"] == N_SEEDS
    assert counts["ch6_evaluate"] == len(CH6_APPROACHES) * N_SEEDS
    assert counts["ch6_tune"] == len(config["tune"]["ch6"]["space"])
    for rule in ("ch6_expert_demo", "ch6_detection_data", "ch6_envelope", "ch6_table", "ch6_figures"):
        assert counts[rule] == 1, (rule, counts)


def test_ch6_failure_causes_read_the_envelope_of_the_same_run(clean_copy):
    """Table 6.2 and the findings get the envelope.json the run measures (the smoke profile too)."""
    result = run_snakemake("-n", "-p", "--configfile", str(PROFILES["smoke"]), cwd=clean_copy)
    assert result.returncode == 0, result.stdout[-3000:]
    table = re.search(r"reap ch6-table .*", result.stdout).group(0)
    findings = re.search(r"reap findings .*", result.stdout).group(0)
    assert "--envelope results/ch6/envelope.json" in table and "envelope.json" not in table.split("--envelope")[0]
    assert "--ch6-envelope results/ch6/envelope.json" in findings
    assert "envelope.json" not in findings.split("--ch6-envelope")[0]  # not among the --evals


@pytest.mark.parametrize(
    "bad, expected",
    [
        ({"ch4": {"trian": {"lr": 0.1}}}, ["ch4.trian: unknown key"]),
        ({"ch4": {"train": {"lr": "abc"}}}, ["ch4.train.lr: 'abc' is not of type 'number'"]),
        (
            {"seeds": [0, 1, 2], "ch4": {"eval": {"episodes": "many"}, "data": {"shard": 2}}},
            ["ch4.eval.episodes: 'many' is not of type 'integer'", "ch4.data.shard: unknown key"],
        ),
    ],
)
def test_invalid_config_fails_at_parse_time(tmp_path, bad, expected):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(bad))
    result = run_snakemake("-n", "--configfile", str(path))
    assert result.returncode != 0
    for message in expected:
        assert message in result.stdout, result.stdout
    assert "Job stats" not in result.stdout  # nothing was scheduled


def test_invalid_config_from_command_line():
    result = run_snakemake("-n", "--config", "ch4={train: {threads: 0, lr: abc}}")
    assert result.returncode != 0
    assert "ch4.train.threads: 0 is less than the minimum of 1" in result.stdout, result.stdout
    assert "ch4.train.lr: 'abc' is not of type 'number'" in result.stdout, result.stdout


def test_sizes_from_command_line(clean_copy):
    result = run_snakemake("-n", "-p", "--configfile", str(PROFILES["smoke"]), "--config", TINY, cwd=clean_copy)
    assert result.returncode == 0, result.stdout
    assert job_counts(result.stdout)["ch4_generate"] == 2 * 2 * 2
    assert "--episodes 1 " in result.stdout and "--episodes 2 " in result.stdout
    assert "--episodes 3 " not in result.stdout


def test_the_plain_command_reads_the_default_profile(clean_copy):
    # README's commands name no profile: Snakemake finds profiles/default beside the Snakefile,
    # and with it rerun-incomplete, so a run killed mid-job resumes with the same command.
    result = run_snakemake("-n", cwd=clean_copy)
    assert result.returncode == 0, result.stdout
    assert "Using workflow specific profile profiles/default" in result.stdout, result.stdout[:2000]
    assert "reap ch4-train --variant" in result.stdout  # printshellcmds
    profile = yaml.safe_load((clean_copy / "profiles" / "default" / "config.yaml").read_text())
    assert profile["rerun-incomplete"] is True


def test_reading_the_workflow_imports_no_torch_optuna_or_simulator(clean_copy):
    # Snakemake reads the workflow, and checks the config, at every invocation: each dry run,
    # each restart after a kill, each SLURM job.  The check reads the architectures' specs
    # (reap.ch5.architecture, reap.ch6.architecture, reap.core.nn.specs), never the networks.
    import subprocess

    from conftest import tool_env

    env = {**tool_env(), "PYTHONPROFILEIMPORTTIME": "1"}
    result = subprocess.run(
        [sys.executable, "-m", "snakemake", "--list-rules", "--configfile", "config/smoke.yaml"],
        cwd=clean_copy, env=env, capture_output=True, text=True, stdin=subprocess.DEVNULL,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    assert "ch5_train" in result.stdout
    imported = set(re.findall(r"^import time:.*\|\s*(\S+)$", result.stderr, flags=re.M))
    assert "reap.chapters" in imported, result.stderr[-2000:]
    assert not imported & {"torch", "optuna", "pybullet", "cv2", "mujoco", "robosuite", "mlflow"}


def test_slurm_profile_places_jobs_and_asks_gpus_for_the_model_jobs(clean_copy, tmp_path):
    cluster = tmp_path / "cluster.yaml"
    cluster.write_text(
        yaml.safe_dump({"device": "cuda", "cluster": {"partition": "cpu", "account": "lab", "gpu_partition": "gpu"}})
    )
    targets = ["results/ch4/data/partial/expert/shard0.hdf5", "results/ch4/random_expert-partial-gray/seed0/model.pt"]
    result = run_snakemake(
        "-n", "--workflow-profile", "profiles/slurm", "--configfile", "config/smoke.yaml", str(cluster),
        "--", *targets, cwd=clean_copy,
    )  # fmt: skip
    assert result.returncode == 0, result.stdout[-3000:]
    assert "Using workflow specific profile profiles/slurm" in result.stdout
    # Each job's block, grouped jobs (indented under their group) included.
    jobs = {m[1]: m[2] for m in re.finditer(r"^\s*rule (\w+):\n((?:\s+\w+: .*\n)+)", result.stdout, re.M)}
    assert "slurm_partition=cpu, slurm_account=lab" in jobs["ch4_generate"] and "gpu=1" not in jobs["ch4_generate"]
    assert "slurm_partition=gpu, slurm_account=lab, gpu=1" in jobs["ch4_train"], jobs["ch4_train"]
    assert "runtime=720" in jobs["ch4_train"]  # the profile's limit for the rule


# ----------------------------------------------------------------------------------------
# The whole DAG against a stand-in CLI that honours the argument contract of `reap`.
# ----------------------------------------------------------------------------------------

STUB = textwrap.dedent(
    '''
    import json, sys
    from pathlib import Path
    import numpy as np
    import yaml

    # The real argument parser: a rule passing a flag the CLI does not know fails here.
    sys.path.insert(0, str(Path.cwd() / "src"))
    from reap.cli import build_parser

    args = build_parser().parse_args()
    print("stub reap", sys.argv[1:])

    def trace(path, n):
        tt = np.arange(n) * 0.05
        np.savez(path, t=tt, x=np.sin(tt), z=np.cos(tt), yaw=tt, finger_force=tt > 1)

    def round_fields():
        """What every evaluation round records of its place (reap.core.rounds)."""
        return {"round": args.round, "first_scene": args.first_scene,
                "round_plan": json.loads(args.plan) if args.plan else None}

    def scenes(n):
        return range(args.first_scene, args.first_scene + n)

    def write_study(best):
        """tuned.yaml and the study summary, as every chapter's tune command writes them."""
        Path(args.out).write_text(yaml.safe_dump({"variant": args.variant, "params": best}))
        summary = Path(args.summary_dir)
        summary.mkdir(parents=True, exist_ok=True)
        (summary / "summary.json").write_text(json.dumps({
            "direction": "minimize", "best_value": 0.5, "best_params": best, "importances": {},
            "trials": [{"state": "COMPLETE"}]}))
        (summary / "history.png").write_bytes(b"png")

    if args.command == "ch4-generate":
        Path(args.out).write_text(json.dumps({k: v for k, v in vars(args).items() if k != "func"}))
    elif args.command == "ch4-train":
        spec = json.loads(args.spec)
        assert set(spec) == {"approach", "observation", "pretrain_random", "randomisation", "train"}, spec
        tuned = yaml.safe_load(Path(args.tuned).read_text()) if args.tuned else None
        assert tuned is None or tuned["variant"] == args.variant
        assert bool(args.random_data) == spec["pretrain_random"], (args.random_data, spec)
        for f in args.random_data + args.expert_data:
            assert json.loads(Path(f).read_text())["randomisation"] == spec["randomisation"]
        out = Path(args.out_dir)
        (out / "model.pt").write_text(json.dumps({"variant": args.variant, "seed": args.seed, "spec": spec}))
        (out / "train_metrics.json").write_text(json.dumps({"loss": [1.0, 0.5]}))
    elif args.command == "ch4-tune":
        space = json.loads(args.space)
        best = {f"train.{k}": v["low"] for k, v in space.items()}
        write_study(best)
    elif args.command == "ch4-evaluate":
        model = json.loads(Path(args.model).read_text())
        assert model["seed"] == args.seed and model["variant"] == args.variant
        succ = [int((i + model["seed"]) % 3 != 0) for i in scenes(args.episodes)]
        Path(args.out).write_text(json.dumps({
            "chapter": "ch4", "variant": args.variant, "seed": model["seed"],
            "randomisation": args.randomisation, "observation": model["spec"]["observation"],
            "episodes": args.episodes, "episode_seed": args.episode_seed, "successes": succ,
            "success_rate": sum(succ) / len(succ), "steps": [10] * len(succ), "inference_ms_mean": 1.0,
            **round_fields()}))
        assert (args.trace is not None) == (args.round == 0)  # episode 0's trace, in round 0 only
        if args.trace:
            trace(args.trace, 40)
    elif args.command == "ch4-expert-trace":
        trace(args.out, 45)
    elif args.command == "ch4-table":
        from reap.ch4.analysis import make_table
        make_table(args.evals, args.out_csv, args.out_md)
    elif args.command == "ch4-figure":
        from reap.ch4.analysis import make_trajectory_figure
        make_trajectory_figure(args.agent, args.expert, args.out_png, args.out_pdf)
    elif args.command == "ch4-probe":
        model = json.loads(Path(args.model).read_text())
        assert Path(args.metrics).parent == Path(args.model).parent
        assert args.random_data, "coverage needs the random trajectories for every variant"
        for f in args.random_data + args.expert_data:
            assert json.loads(Path(f).read_text())["randomisation"] == model["spec"]["randomisation"]
        assert {json.loads(Path(f).read_text())["kind"] for f in args.random_data} == {"random"}
        Path(args.out).write_text(json.dumps({"variant": model["variant"], "seed": model["seed"]}))
    elif args.command == "ch4-pretraining-figure":
        probes = [json.loads(Path(f).read_text()) for f in args.probes]
        assert len({p["seed"] for p in probes}) == 1  # one training seed probed
        evals = {json.loads(Path(f).read_text())["variant"] for f in args.evals}
        assert evals == {p["variant"] for p in probes}, (evals, probes)
        for out in (args.out_png, args.out_pdf):
            Path(out).write_bytes(b"figure")
    elif args.command == "ch5-generate":
        assert all(1 <= m <= 4 for m in args.mockups), args.mockups  # mock-up 5 is held out
        Path(args.out).write_text(json.dumps({k: v for k, v in vars(args).items() if k != "func"}))
    elif args.command == "ch5-train":
        spec = json.loads(args.spec)
        assert set(spec) == {"model", "train"} and {"encoder", "bottleneck", "head"} <= set(spec["model"]), spec
        tuned = yaml.safe_load(Path(args.tuned).read_text()) if args.tuned else None
        assert tuned is None or tuned["variant"] == args.variant
        assert all(json.loads(Path(f).read_text())["mockups"] for f in args.data)
        out = Path(args.out_dir)
        (out / "model.pt").write_text(json.dumps({"variant": args.variant, "seed": args.seed, "spec": spec}))
        (out / "train_metrics.json").write_text(json.dumps({"val_loss": 0.5}))
    elif args.command == "ch5-tune":
        space = json.loads(args.space)
        best = {f"model.{k}": v["low"] for k, v in space.items()}
        from reap.ch5.tune import apply_ch5_params
        apply_ch5_params(json.loads(args.spec), best)  # the tuned keys land in the spec
        write_study(best)
    elif args.command == "ch5-evaluate":
        model = json.loads(Path(args.model).read_text())
        assert model["seed"] == args.seed and model["variant"] == args.variant
        Path(args.out).write_text(json.dumps({"chapter": "ch5", "variant": args.variant, "seed": args.seed,
                                              "trials": args.trials, "eval_seed": args.eval_seed,
                                              "successes": [i % 2 for i in scenes(args.trials)], **round_fields()}))
        if args.trace:
            trace(args.trace, 30)
            np.savez(args.embeddings, embeddings=np.zeros((3, 4)))
    elif args.command == "ch5-expert-trace":
        trace(args.out, 30)
        Path(args.out_eval).write_text(json.dumps({"chapter": "ch5", "variant": "Expert", "seed": 0,
                                                   "trials": args.trials, "eval_seed": args.eval_seed}))
    elif args.command == "ch5-table":
        records = [json.loads(Path(f).read_text()) for f in args.evals]
        assert len({r["eval_seed"] for r in records}) == 1  # the same trials for every model
        rows = sorted({r["variant"] for r in records})
        Path(args.out_csv).write_text("variant\\n" + "\\n".join(rows) + "\\n")
        Path(args.out_md).write_text("| variant |\\n|---|\\n" + "\\n".join(f"| {r} |" for r in rows) + "\\n")
    elif args.command == "ch5-scaling-figure":
        for out in (args.out_png, args.out_pdf, args.out_csv):
            Path(out).write_text(json.dumps(sorted(args.evals)))
    elif args.command == "ch5-figures":
        for n in (7, 8, 9):
            for ext in ("png", "pdf"):
                (Path(args.out_dir) / f"fig_5_{n}.{ext}").write_bytes(b"figure")
    elif args.command in ("ch6-spiral", "ch6-expert-demo", "ch6-detection-data"):
        Path(args.out).write_text(json.dumps({k: v for k, v in vars(args).items() if k != "func"}))
    elif args.command in ("ch6-train", "ch6-train-detector"):
        spec = json.loads(args.spec)
        variant = getattr(args, "variant", "yolo-vs")
        data = args.data if isinstance(args.data, list) else [args.data]
        inputs = [json.loads(Path(f).read_text()) for f in data]
        assert all(("indices" in d) == (variant != "yolo-vs") for d in inputs), (variant, inputs)
        tuned = yaml.safe_load(Path(args.tuned).read_text()) if getattr(args, "tuned", None) else None
        assert tuned is None or tuned["variant"] == variant
        from reap.ch6.spec import resolve_detector_spec, resolve_train_spec
        resolve_detector_spec(spec, args.seed) if variant == "yolo-vs" else resolve_train_spec(variant, spec, args.seed)
        out = Path(args.out_dir)
        (out / "model.pt").write_text(json.dumps({"variant": variant, "seed": args.seed}))
        (out / "train_metrics.json").write_text(json.dumps({"val_tp_error_mm": 5.0}))
    elif args.command == "ch6-tune":
        best = {k if "." in k else f"train.{k}": v["low"] for k, v in json.loads(args.space).items()}
        from reap.ch6.tune import apply_ch6_params
        apply_ch6_params(json.loads(args.spec), best)
        write_study(best)
    elif args.command == "ch6-evaluate":
        model = json.loads(Path(args.model).read_text())
        assert model["seed"] == args.seed and model["variant"] == args.variant
        assert "n_mushrooms" in json.loads(Path(args.demo).read_text())  # the expert demo, not a shard
        Path(args.out).write_text(json.dumps({"chapter": "ch6", "variant": args.variant, "seed": args.seed,
                                              "trials": args.trials, "eval_seed": args.eval_seed,
                                              "successes": [i % 2 for i in scenes(args.trials)], **round_fields()}))
        for path in (args.trace, args.offline, args.embeddings, args.visited):
            if path:
                np.savez(path, x=np.zeros(3))
    elif args.command == "ch6-diagnose":
        model = json.loads(Path(args.model).read_text())
        assert len(args.data) >= 1 and Path(args.visited).is_file()
        Path(args.out).write_text(json.dumps({"variant": model["variant"], "seed": model["seed"]}))
    elif args.command == "ch6-diagnosis-figure":
        records = [json.loads(Path(f).read_text()) for f in args.diagnoses]
        assert sorted(r["variant"] for r in records) == sorted(["vq-rec", "vq-norec", "cnn-c2f"])
        for path in (args.out_png, args.out_pdf):
            Path(path).write_bytes(b"figure")
    elif args.command == "ch6-evaluate-baseline":
        assert "n_mushrooms" in json.loads(Path(args.demo).read_text())  # the expert demo
        Path(args.out).write_text(json.dumps({"chapter": "ch6", "variant": args.baseline, "seed": 0,
                                              "trials": args.trials, "eval_seed": args.eval_seed}))
    elif args.command == "ch6-envelope":
        assert 0.0 in args.dxy_mm and 0.0 in args.dz_mm
        for path in (args.out_json, args.out_png, args.out_pdf):
            Path(path).write_text(json.dumps({"trials": args.trials}))
    elif args.command == "ch6-table":
        records = [json.loads(Path(f).read_text()) for f in args.evals]
        assert len({r["eval_seed"] for r in records}) == 1
        rows = sorted({r["variant"] for r in records})
        for path in (args.out_csv, args.out_causes):
            Path(path).write_text("approach\\n" + "\\n".join(rows) + "\\n")
        Path(args.out_md).write_text("| approach |\\n|---|\\n" + "\\n".join(f"| {r} |" for r in rows) + "\\n")
    elif args.command == "ch6-figures":
        assert len(args.offline) == len(args.embeddings) == 3
        for n in (8, 9, 10):
            for ext in ("png", "pdf"):
                (Path(args.out_dir) / f"fig_6_{n}.{ext}").write_bytes(b"figure")
    elif args.command == "ch7a-source":
        Path(args.out).write_text(json.dumps({"task": args.task, "source": args.source, "demos": args.demos}))
    elif args.command == "ch7a-obs":
        raw = json.loads(Path(args.raw).read_text())
        Path(args.out).write_text(json.dumps({**raw, "image_size": args.image_size}))
    elif args.command == "ch7a-tune":
        assert json.loads(Path(args.obs).read_text())["task"] == args.task
        best = {f"model.{k}": v["low"] for k, v in json.loads(args.space).items()}
        from reap.ch7a.tune import apply_ch7a_params
        apply_ch7a_params(json.loads(args.spec), best)
        write_study(best)
    elif args.command == "ch7a-train":
        spec = json.loads(args.spec)
        assert set(spec) == {"model", "train"} and {"encoder", "head"} <= set(spec["model"]), spec
        assert json.loads(Path(args.obs).read_text())["task"] == args.task
        tuned = yaml.safe_load(Path(args.tuned).read_text()) if args.tuned else None
        assert (tuned is not None) == (args.pipeline in CH7A_TUNED_PIPELINES), (args.pipeline, tuned)
        assert tuned is None or (tuned["variant"] == args.pipeline and f"/{args.task}/" in args.tuned)
        out = Path(args.out_dir)
        (out / "model.pt").write_text(json.dumps({"task": args.task, "pipeline": args.pipeline, "seed": args.seed}))
        (out / "train_metrics.json").write_text(json.dumps({"val_loss": 0.5}))
    elif args.command == "ch7a-evaluate":
        model = json.loads(Path(args.model).read_text())
        assert json.loads(Path(args.obs).read_text())["task"] == model["task"]
        succ = [int((i + model["seed"]) % 2 == 0) for i in scenes(args.episodes)]
        Path(args.out).write_text(json.dumps({
            "chapter": "ch7a", "task": model["task"], "pipeline": model["pipeline"], "seed": model["seed"],
            "variant": model["task"] + "/" + model["pipeline"], "episode_seed": args.episode_seed,
            "successes": succ, "initial_state_sha256": [str(i) for i in scenes(args.episodes)], **round_fields()}))
        if args.trace:
            np.savez(args.trace, x=np.zeros(3))
    elif args.command == "ch7a-table":
        from reap.ch7a.analysis import make_table
        make_table(args.evals, args.out_csv, args.out_md, tasks=args.tasks)
    elif args.command == "ch7a-figures":
        assert len(args.traces) == len(args.tasks) and args.sequence_task in args.tasks
        from reap.ch7a.tasks import SEQUENCE_FIGURE, task
        for stem in [task(t).figure for t in args.tasks] + [SEQUENCE_FIGURE]:
            for ext in ("png", "pdf"):
                (Path(args.out_dir) / f"{stem}.{ext}").write_bytes(b"figure")
    elif args.command == "ch7b-data":
        Path(args.out).write_text(json.dumps({"demos": args.demos, "seed": args.seed}))
    elif args.command == "ch7b-train":
        spec = json.loads(args.spec)
        assert set(spec) == {"model", "train"} and {"encoder", "goal", "head"} <= set(spec["model"]), spec
        assert all("demos" in json.loads(Path(f).read_text()) for f in args.shards)
        out = Path(args.out_dir)
        mode = spec["model"]["goal"]["mode"]
        assert out.parts[-2] == mode and out.parts[-3] == args.pipeline, out
        (out / "model.pt").write_text(json.dumps({"pipeline": args.pipeline, "mode": mode, "seed": args.seed}))
        (out / "train_metrics.json").write_text(json.dumps({"val_loss": 0.5}))
    elif args.command == "ch7b-evaluate":
        model = json.loads(Path(args.model).read_text())
        outcomes = ["picked" if (i + model["seed"]) % 2 == 0 else "missed" for i in scenes(args.trials)]
        Path(args.out).write_text(json.dumps({
            "chapter": "ch7b", "pipeline": model["pipeline"], "mode": model["mode"], "seed": model["seed"],
            "variant": model["pipeline"] + "/" + model["mode"], "outcomes": outcomes,
            "successes": [int(o == "picked") for o in outcomes],
            "scene_sha256": [f"{args.episode_seed}-{i}" for i in scenes(args.trials)], **round_fields()}))
        if args.trace:
            np.savez(args.trace, tracked_px=np.zeros((3, 2)), true_px=np.ones((3, 2)), tracking=np.ones(3, bool))
    elif args.command == "ch7b-readout":
        model = json.loads(Path(args.model).read_text())
        assert 0 < args.valid_fraction < 1 and all("demos" in json.loads(Path(f).read_text()) for f in args.shards)
        Path(args.out).write_text(json.dumps({
            "pipeline": model["pipeline"], "mode": model["mode"], "seed": model["seed"],
            "target_pixel_r2": {"x": 0.5, "y": 0.25}}))
    elif args.command == "ch7b-tables":
        from reap.ch7b.analysis import make_tables
        assert len(args.readouts) == len(args.evals)
        make_tables(args.evals, args.out_csv, args.out_pairs_csv, args.out_md, args.readouts)
    elif args.command == "ch7b-figures":
        assert len(args.traces) == len(args.labels)
        for out in (args.out_goal_png, args.out_goal_pdf, args.out_drift_png, args.out_drift_pdf):
            Path(out).write_bytes(b"figure")
    elif args.command == "ch7b-slot-figures":
        assert args.modes == ["drawn", "coords"], args.modes
        assert [Path(t).parts[2:4] for t in args.traces] == [("ModifiedDP", "drawn"), ("ModifiedDP", "coords")]
        for out in (args.out_fig_png, args.out_fig_pdf, args.out_seq_png, args.out_seq_pdf):
            Path(out).write_bytes(b"figure")
    elif args.command == "bundle-export":
        model = json.loads(Path(args.model).read_text())
        assert args.policy_id.split("/", 1)[1] == model["variant"] + "/seed" + str(model["seed"]), args.policy_id
        assert json.loads(Path(args.eval).read_text())["variant"] == model["variant"]
        Path(args.out_dir, "manifest.json").write_text(json.dumps({"policy_id": args.policy_id}))
    elif args.command == "bundle-verify":
        manifest = json.loads(Path(args.bundle, "manifest.json").read_text())
        Path(args.out).write_text(json.dumps({"policy_id": manifest["policy_id"]}))
    elif args.command == "merge-rounds":
        # the real merge, with every per-scene list of the stand-in records concatenated
        from reap.core.io import write_json_atomic
        from reap.core.rounds import merge_round_records, read_round_records
        records = read_round_records(args.rounds)
        per_scene = [k for k, v in records[0].items() if isinstance(v, list) and len(v) == len(records[0]["successes"])]
        per_scene.sort(key=lambda k: k != "successes")
        def summarise(r):
            n = len(r["successes"])
            return {"trials": n, **({"episodes": n} if "episodes" in r else {}),
                    **({"success_rate": sum(r["successes"]) / n} if "success_rate" in r else {})}
        merged = merge_round_records(records, per_scene=per_scene, summarise=summarise)
        write_json_atomic(args.out, merged)
    elif args.command == "decide":
        from reap.chapters import decide
        decide(args.chapter, args.round, json.loads(args.plan), args.rounds, args.previous, args.out)
    elif args.command == "findings":
        assert {Path(f).parts[1] for f in args.evals} == {"ch4", "ch5", "ch6", "ch7a", "ch7b"}
        Path(args.out_json).write_text(json.dumps({"findings": []}))
        Path(args.out_md).write_text("## Findings\\n\\nstub findings\\n")
    elif args.command == "glance":
        from reap.core import glance
        block = glance.glance_block(glance.load_findings(args.findings), commit="stub", date="2026-01-01",
                                    profile="smoke", archive=args.findings)
        Path(args.out).write_text(block)
    elif args.command == "provenance":
        assert {Path(f).parts[1] for f in args.evals} == {args.chapter}, (args.chapter, args.evals)
        from reap.core.provenance import write_table_provenance
        write_table_provenance(args.table, args.chapter, args.evals, args.out)
    elif args.command == "report":
        from reap.chapters import build_report
        build_report(args.inputs, args.out)
    '''
)


@pytest.fixture(scope="module")
def stub_run(tmp_path_factory):
    """The smoke DAG run once with the stand-in CLI in a copy of the workflow."""
    root = copy_workflow(tmp_path_factory.mktemp("stubdag"))
    bindir = root / "stubbin"
    bindir.mkdir()
    stub = bindir / "reap"
    stub.write_text(f"#!{sys.executable}\n" + STUB.replace("CH7A_TUNED_PIPELINES", repr(tuple(CH7A_TUNED))))
    stub.chmod(0o755)
    smoke = root / "config" / "smoke.yaml"  # the copy's: two seeds, so every rule aggregates over seeds
    text = smoke.read_text()
    assert yaml.safe_load(text)["seeds"] == [0], "the stand-in DAG adds seed 1 to the smoke profile's seed 0"
    smoke.write_text(text.replace("\nseeds: [0]\n", "\nseeds: [0, 1]\n"))
    assert yaml.safe_load(smoke.read_text())["seeds"] == list(range(STUB_SEEDS))
    # ~220 jobs, each a Python process: minutes, more on a loaded machine
    result = run_snakemake(
        "--cores", "2", "--configfile", "config/smoke.yaml", cwd=root, path_prefix=bindir, timeout=1800
    )  # fmt: skip
    return root, bindir, result


def test_stub_dag_builds_every_output(stub_run):
    root, _, result = stub_run
    assert result.returncode == 0, result.stdout[-5000:]
    results = root / "results"
    for target in ("ch4/table_4_2.csv", "ch4/table_4_2.md", "ch4/fig_4_5.png", "ch4/fig_4_5.pdf", "report.md"):
        assert (results / target).is_file(), target
    assert (results / "ch4/fig_4_pretraining.png").is_file() and (results / "ch4/fig_4_pretraining.pdf").is_file()
    assert len(list(results.glob("ch4/*/seed*/eval.json"))) == N_VARIANTS * STUB_SEEDS
    rows = (results / "ch4" / "table_4_2.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + N_VARIANTS
    assert len(list(results.glob("ch4/*/tuned.yaml"))) == N_VARIANTS
    for target in CH5_OUTPUTS:
        assert (results / target).is_file(), target
    assert len(list(results.glob("ch5/*/seed*/eval.json"))) == len(CH5_ARCHS) * STUB_SEEDS
    assert sorted(p.parent.name for p in results.glob("ch5/*/tuned.yaml")) == sorted(CH5_TUNED)
    for rule in (
        "ch4_generate",
        "ch4_tune",
        "ch4_train",
        "ch4_evaluate",
        "ch4_expert_trace",
        "ch4_table",
        "ch4_figure",
        "ch4_probe",
        "ch4_pretraining_figure",
        "ch5_generate",
        "ch5_tune",
        "ch5_train",
        "ch5_evaluate",
        "ch5_expert_trace",
        "ch5_table",
        "ch5_figures",
        "findings",
        "report",
    ):
        logs = list((results / "logs" / rule).glob("*.log"))
        assert logs and all("stub reap" in log.read_text() for log in logs), rule
    report = (results / "report.md").read_text()
    assert report.index("## Findings") < report.index("## Chapters") < report.index("## Chapter 4")
    assert "![Fig 4.5" in report and "| Random + Expert | Full | Grayscale |" in report
    assert "## Hyperparameter search (Optuna)" in report
    assert "## Chapter 5" in report and "![Fig 5.9" in report and "| ConvVQDense |" in report
    for target in CH6_OUTPUTS:
        assert (results / target).is_file(), target
    assert len(list(results.glob("ch6/*/seed*/eval.json"))) == len(CH6_APPROACHES) * STUB_SEEDS
    assert sorted(p.parent.name for p in results.glob("ch6/*/tuned.yaml")) == CH6_TUNED
    for rule in (
        "ch6_spiral",
        "ch6_expert_demo",
        "ch6_detection_data",
        "ch6_tune",
        "ch6_train",
        "ch6_train_detector",
        "ch6_evaluate",
        "ch6_table",
        "ch6_figures",
    ):
        logs = list((results / "logs" / rule).glob("*.log"))
        assert logs and all("stub reap" in log.read_text() for log in logs), rule
    assert "## Chapter 6" in report and "![Fig 6.10" in report and "| vq-rec |" in report
    for target in CH7A_OUTPUTS:
        assert (results / target).is_file(), target
    assert len(list(results.glob("ch7a/*/*/seed*/eval.json"))) == len(CH7A_TASKS) * len(CH7A_PIPELINES) * STUB_SEEDS
    assert sorted(str(p.relative_to(results)) for p in results.glob("ch7a/*/*/tuned.yaml")) == sorted(
        f"ch7a/{t}/{p}/tuned.yaml" for t in CH7A_TASKS for p in CH7A_TUNED
    )
    for rule in ("ch7a_source", "ch7a_obs", "ch7a_tune", "ch7a_train", "ch7a_evaluate", "ch7a_table", "ch7a_figures"):
        logs = list((results / "logs" / rule).glob("*.log"))
        assert logs and all("stub reap" in log.read_text() for log in logs), rule
    assert "## Chapter 7a" in report and "![Fig 7.9" in report and "| ModifiedDP |" in report
    for target in CH7B_OUTPUTS:
        assert (results / target).is_file(), target
    assert len(list(results.glob("ch7b/*/*/seed*/eval.json"))) == len(CH7B_RUNS) * STUB_SEEDS
    ch7b_rules = ("ch7b_shard", "ch7b_train", "ch7b_evaluate", "ch7b_readout", "ch7b_tables", "ch7b_figures")
    for rule in (*ch7b_rules, "ch7b_slot_figures"):
        logs = list((results / "logs" / rule).glob("*.log"))
        assert logs and all("stub reap" in log.read_text() for log in logs), rule
    for policy_id in ("ch4/random_expert-full-gray/seed0", "ch5/ConvVQDense/seed0"):  # smoke builds the defaults
        assert json.loads((results / f"bundles/{policy_id}.verification.json").read_text()) == {"policy_id": policy_id}
    assert "## Chapter 7b" in report and "![Fig 7.5" in report and "![Fig 7.11" in report and "**Table 7.2**" in report
    assert "**What each seed's features determine**" in report


def _dry_run(root, bindir, *args):
    return run_snakemake("-n", "-p", "--configfile", "config/smoke.yaml", *args, cwd=root, path_prefix=bindir)


def test_stub_dag_is_up_to_date_after_a_run(stub_run):
    root, bindir, result = stub_run
    assert result.returncode == 0
    again = _dry_run(root, bindir)
    assert again.returncode == 0 and "Nothing to be done" in again.stdout, again.stdout[-3000:]


def test_a_code_edit_refreshes_provenance_and_report_but_retrains_nothing(stub_run):
    root, bindir, result = stub_run
    assert result.returncode == 0
    for table in ("ch4/table_4_2", "ch5/table_5_1", "ch6/table_6_2"):
        prov = json.loads((root / "results" / f"{table}.provenance.json").read_text())
        assert prov["rows"] and prov["table"] == table.split("/")[1]
    assert "## Where the numbers came from" in (root / "results" / "report.md").read_text()
    source = root / "src" / "reap" / "ch4" / "expert.py"
    original = source.read_text()
    try:
        source.write_text(original + "\n# an edit\n")
        dry = _dry_run(root, bindir)
    finally:
        source.write_text(original)
    assert dry.returncode == 0, dry.stdout[-3000:]
    counts = {k: v for k, v in job_counts(dry.stdout).items() if k not in ("all", "total")}
    assert counts == {"table_provenance": 1, "report": 1}, counts
    assert "--chapter ch4 --table table_4_2" in dry.stdout


def test_changing_one_variant_reruns_only_that_variant(stub_run, tmp_path):
    root, bindir, result = stub_run
    assert result.returncode == 0
    override = tmp_path / "override.yaml"
    override.write_text(
        yaml.safe_dump({"ch4": {"variants": {"random_expert-full-gray": {"train": {"epochs": {"joint": 9}}}}}})
    )
    dry = _dry_run(root, bindir, "--configfile", "config/smoke.yaml", str(override))
    assert dry.returncode == 0, dry.stdout[-3000:]
    trained = re.findall(r"reap ch4-train --variant (\S+)", dry.stdout)
    evaluated = re.findall(r"reap ch4-evaluate --variant (\S+)", dry.stdout)
    assert trained == evaluated == ["random_expert-full-gray"] * STUB_SEEDS, dry.stdout[-3000:]
    counts = job_counts(dry.stdout)
    assert "ch4_generate" not in counts and "ch4_figure" not in counts, counts


def test_changing_one_ch5_architecture_reruns_only_its_jobs(stub_run, tmp_path):
    root, bindir, result = stub_run
    assert result.returncode == 0
    override = tmp_path / "override.yaml"
    override.write_text(
        yaml.safe_dump({"ch5": {"variants": {"ConvVQDP": {"head": {"type": "diffusion", "action_steps": 4}}}}})
    )
    dry = _dry_run(root, bindir, "--configfile", "config/smoke.yaml", str(override))
    assert dry.returncode == 0, dry.stdout[-3000:]
    trained = re.findall(r"reap ch5-train --variant (\S+)", dry.stdout)
    evaluated = re.findall(r"reap ch5-evaluate --variant (\S+)", dry.stdout)
    assert trained == evaluated == ["ConvVQDP"] * STUB_SEEDS, dry.stdout[-3000:]
    counts = job_counts(dry.stdout)
    assert counts["ch5_table"] == counts["ch5_figures"] == 1, counts
    assert not {"ch5_generate", "ch5_tune", "ch4_train", "ch5_expert_trace"} & set(counts), counts


def test_changing_the_search_space_reruns_tuning_and_what_follows_only(stub_run, tmp_path):
    root, bindir, result = stub_run
    assert result.returncode == 0
    override = tmp_path / "space.yaml"
    override.write_text(
        yaml.safe_dump(
            {"tune": {"ch4": {"space": {"lr": {"type": "float", "low": 1.0e-4, "high": 1.0e-3, "log": True}}}}}
        )
    )
    dry = _dry_run(root, bindir, "--configfile", "config/smoke.yaml", str(override))
    assert dry.returncode == 0, dry.stdout[-3000:]
    counts = job_counts(dry.stdout)
    assert counts["ch4_tune"] == N_VARIANTS and counts["ch4_train"] == N_VARIANTS * STUB_SEEDS, counts
    assert "ch4_generate" not in counts and "ch4_expert_trace" not in counts, counts


def test_changing_one_ch7a_pipeline_reruns_only_its_jobs(stub_run, tmp_path):
    root, bindir, result = stub_run
    assert result.returncode == 0
    override = tmp_path / "dp.yaml"
    override.write_text(yaml.safe_dump({"ch7a": {"pipelines": {"ModifiedDP": {"encoder": {"slots": 3}}}}}))
    dry = _dry_run(root, bindir, "--configfile", "config/smoke.yaml", str(override))
    assert dry.returncode == 0, dry.stdout[-3000:]
    counts = job_counts(dry.stdout)
    runs = len(CH7A_TASKS) * STUB_SEEDS
    assert counts["ch7a_train"] == counts["ch7a_evaluate"] == runs, counts
    assert counts["ch7a_figures"] == 1, counts  # they show ModifiedDP's slots
    assert "ch7a_tune" not in counts and "ch7a_obs" not in counts, counts


def test_tuning_disabled_means_no_tune_jobs(stub_run):
    root, bindir, _ = stub_run
    dry = _dry_run(root, bindir, "--config", "tune={enabled: false}", "--forceall")
    assert dry.returncode == 0, dry.stdout[-3000:]
    counts = job_counts(dry.stdout)
    assert "ch4_tune" not in counts and counts["ch4_train"] == N_VARIANTS * STUB_SEEDS, counts
    assert "--tuned" not in dry.stdout


def test_scaling_study_is_its_own_target(stub_run):
    root, bindir, result = stub_run
    assert result.returncode == 0
    scaling = yaml.safe_load(PROFILES["smoke"].read_text())["ch5"]["scaling"]
    dry = _dry_run(root, bindir, "--", "results/ch5/fig_5_scaling.png")
    assert dry.returncode == 0, dry.stdout[-3000:]
    counts = job_counts(dry.stdout)
    runs = len(scaling["variants"]) * len(scaling["demonstrations"]) * STUB_SEEDS
    assert counts["ch5_scaling_generate"] == scaling["shards"]
    assert counts["ch5_scaling_train"] == counts["ch5_scaling_evaluate"] == runs
    assert counts["ch5_scaling_figure"] == 1 and "ch5_train" not in counts  # Table 5.1's models are not rebuilt
    assert '"demonstrations": 2' in dry.stdout  # each model's spec names its data size


def test_tables_aggregate_every_seed(stub_run):
    # The stand-in's outcomes differ by seed, and chapters 4, 7a and 7b's tables are built by
    # their real code (chapters 5 and 6 take two seeds in their own table tests): each row's
    # mean and spread come from both seeds.
    import pandas as pd

    root, _, result = stub_run
    assert result.returncode == 0
    results = root / "results"
    table = pd.read_csv(results / "ch4" / "table_4_2.csv")
    assert (table["n_seeds"] == STUB_SEEDS).all() and (table["seeds"] == "0;1").all()
    assert table["success_std_pct"].notna().all()
    for path in (results / "ch7a" / "table_7_1.csv", results / "ch7b" / "table_7_2.csv"):
        table = pd.read_csv(path)
        assert (table["n_seeds"] == STUB_SEEDS).all() and table["success_std"].notna().all(), path
    assert "50 ± 71%" in (results / "ch7b" / "table_7_2.md").read_text()  # one pick in two seeds' trials


def test_a_seed_added_later_runs_only_that_seeds_jobs(stub_run):
    root, bindir, result = stub_run
    assert result.returncode == 0
    dry = _dry_run(root, bindir, "--config", "seeds=[0, 1, 2]", "--", "results/ch4/table_4_2.csv")
    assert dry.returncode == 0, dry.stdout[-3000:]
    # seed 2's trainings and first rounds; the decision after round 0 reads the new seed, so the
    # merges that depend on it are listed until it has run (a dry run cannot read it)
    counts = job_counts(dry.stdout)
    assert {k: counts[k] for k in ("ch4_train", "ch4_evaluate", "ch4_table")} == {
        "ch4_train": N_VARIANTS, "ch4_evaluate": N_VARIANTS, "ch4_table": 1
    }, dry.stdout[-3000:]  # fmt: skip
    assert set(counts) == {"ch4_train", "ch4_evaluate", "ch4_eval", "decide_round", "ch4_table", "total"}, counts
    trained = re.findall(r"reap ch4-train --variant \S+ .* --seed (\d+) ", dry.stdout)
    evaluated = re.findall(r"reap ch4-evaluate --variant \S+ .* --seed (\d+) ", dry.stdout)
    assert trained == evaluated == ["2"] * N_VARIANTS, dry.stdout[-3000:]  # seeds 0 and 1 are up to date


def test_targeted_rerun_of_one_eval(stub_run):
    root, bindir, result = stub_run
    assert result.returncode == 0
    target = "results/ch4/random_expert-full-gray/seed0/eval.json"
    first_round = "results/ch4/random_expert-full-gray/seed0/rounds/round0.json"
    dry = _dry_run(root, bindir, "--forcerun", first_round, "--", target)
    assert dry.returncode == 0, dry.stdout[-3000:]
    # the model's first round again, the decision that reads it, and the merge that follows it
    assert job_counts(dry.stdout) == {"ch4_evaluate": 1, "decide_round": 1, "ch4_eval": 1, "total": 3}


# ----------------------------------------------------------------------------------------
# The real smoke DAG, end to end (minutes). REAP_E2E_TINY=1 shrinks sizes further, through
# --config only, so that it exercises exactly the same rules and code paths.
# ----------------------------------------------------------------------------------------

TINY = "ch4={data: {expert_episodes: 2, random_episodes: 2, shards: 2}, eval: {episodes: 2}}"
# Keys that differ between two runs of the same job: timings and the MLflow run id.
TIMING_KEYS = re.compile(r"(time|_ms|_s$|seconds|duration|wall|mlflow_run_id)")


@pytest.fixture(scope="module")
def e2e_run(tmp_path_factory):
    root = copy_workflow(tmp_path_factory.mktemp("e2e"))
    # Three job slots on CI's two cores: between two jobs Snakemake records one and starts the
    # next (a second or two), and the light jobs (round merges, tables) take a slot; a third
    # slot keeps both cores at work across those gaps.
    args = ["--cores", "3", "--configfile", "config/smoke.yaml"]
    if os.environ.get("REAP_E2E_TINY"):
        args += ["--config", TINY]
    # `all` and the data-scaling study, which is its own target
    result = run_snakemake(*args, "--", "all", "results/ch5/fig_5_scaling.png", cwd=root, timeout=3600)
    return root, args, result


@pytest.mark.e2e
def test_smoke_dag_end_to_end(e2e_run):
    root, _, result = e2e_run
    results = root / "results"
    assert result.returncode == 0, result.stdout[-8000:]
    for target in ("ch4/table_4_2.csv", "ch4/table_4_2.md", "ch4/fig_4_5.png", "ch4/fig_4_5.pdf", "report.md"):
        assert (results / target).is_file() and (results / target).stat().st_size > 0, target
    evals = sorted(results.glob("ch4/*/seed*/eval.json"))
    assert len(evals) == N_VARIANTS * N_SEEDS
    for path in evals:
        record = json.loads(path.read_text())
        assert record["episodes"] == len(record["successes"]) > 0
        assert 0.0 <= record["success_rate"] <= 1.0
    rows = (results / "ch4" / "table_4_2.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + N_VARIANTS
    assert (results / "mlflow.db").is_file()
    assert "## Chapter 4" in (results / "report.md").read_text()
    for target in CH5_OUTPUTS:
        assert (results / target).is_file() and (results / target).stat().st_size > 0, target
    ch5_evals = sorted(results.glob("ch5/*/seed*/eval.json"))
    assert len(ch5_evals) == len(CH5_ARCHS) * N_SEEDS
    trials = {json.loads(p.read_text())["eval_seed"] for p in ch5_evals}
    assert len(trials) == 1  # every model met the same trials
    rows = (results / "ch5" / "table_5_1.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + 1 + len(CH5_ARCHS)  # header, the expert, the architectures
    assert rows[1].startswith("Expert,")
    scaling = yaml.safe_load(PROFILES["smoke"].read_text())["ch5"]["scaling"]
    rows = (results / "ch5" / "scaling.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + len(scaling["variants"]) * len(scaling["demonstrations"])
    assert (results / "ch5" / "fig_5_scaling.png").stat().st_size > 1000
    n = {json.loads(p.read_text())["n_demonstrations"] for p in results.glob("ch5/scaling/*/n*/seed*/eval.json")}
    assert n == set(scaling["demonstrations"])
    assert "## Chapter 5" in (results / "report.md").read_text()
    for target in CH6_OUTPUTS:
        assert (results / target).is_file() and (results / target).stat().st_size > 0, target
    ch6_evals = [json.loads(p.read_text()) for p in sorted(results.glob("ch6/*/seed*/eval.json"))]
    assert len(ch6_evals) == len(CH6_APPROACHES) * N_SEEDS
    assert len({r["eval_seed"] for r in ch6_evals}) == 1
    rows = (results / "ch6" / "table_6_2.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + len(CH6_APPROACHES) + len(CH6_BASELINES)
    assert {r.split(",")[0] for r in rows[1:]} == set(CH6_APPROACHES) | set(CH6_BASELINES)
    envelope = json.loads((results / "ch6" / "envelope.json").read_text())
    assert set(envelope["tolerances"]) >= {"xy_mm", "z_above_mm", "z_below_mm"}
    assert "## Chapter 6" in (results / "report.md").read_text()
    for target in CH7A_OUTPUTS:
        assert (results / target).is_file() and (results / target).stat().st_size > 0, target
    ch7a_evals = [json.loads(p.read_text()) for p in sorted(results.glob("ch7a/*/*/seed*/eval.json"))]
    assert len(ch7a_evals) == len(CH7A_TASKS) * len(CH7A_PIPELINES) * N_SEEDS
    for task in CH7A_TASKS:  # every pipeline and seed of a task started from the same states
        assert len({tuple(r["initial_state_sha256"]) for r in ch7a_evals if r["task"] == task}) == 1
    rows = (results / "ch7a" / "table_7_1.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + len(CH7A_TASKS) * len(CH7A_PIPELINES)
    assert "## Chapter 7a" in (results / "report.md").read_text()
    for target in CH7B_OUTPUTS:
        assert (results / target).is_file() and (results / target).stat().st_size > 0, target
    ch7b_evals = [json.loads(p.read_text()) for p in sorted(results.glob("ch7b/*/*/seed*/eval.json"))]
    assert sorted({(r["pipeline"], r["mode"]) for r in ch7b_evals}) == sorted(CH7B_RUNS)
    assert len(ch7b_evals) == len(CH7B_RUNS) * N_SEEDS
    assert len({r["scenes_sha256"] for r in ch7b_evals}) == 1  # every pipeline met the same scenes
    assert all(set(r["outcomes"]) <= {"picked", "wrong mushroom", "missed"} for r in ch7b_evals)
    rows = (results / "ch7b" / "table_7_2.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + len(CH7B_RUNS)
    assert "## Chapter 7b" in (results / "report.md").read_text()
    # the default bundles: exported, their runners matching the trained policies, driven on their trials;
    # the bundle's own rollouts (bundle_successes) against the eager evaluation's, trial by trial
    for chapter, variant in (("ch4", "random_expert-full-gray"), ("ch5", "ConvVQDense"), ("ch6", "vq-rec")):
        check = json.loads((results / f"bundles/{chapter}/{variant}/seed0.verification.json").read_text())
        eager = json.loads((results / f"{chapter}/{variant}/seed0/eval.json").read_text())["successes"]
        loop = check["closed_loop"]
        assert check["parity"]["ok"] and loop["trials"] == len(eager) and loop["bundle_successes"] == eager, check
        assert loop["trials_that_differ"] == [], check
    findings = json.loads((results / "findings.json").read_text())["findings"]
    from reap.chapters import findings as thesis_findings

    assert [f["id"] for f in findings] == [f.id for f in thesis_findings()]
    assert all(f["verdict"] in ("holds", "reversed", "unresolved", "not_run") for f in findings)
    assert {f["id"] for f in findings if f["chapter"] == "ch7b"} == {"6"}
    assert {f["id"].split(".")[0] for f in findings if f["chapter"] == "ch7a"} == {"5"}
    # the findings that compare a variant or a task the smoke profile leaves out are not_run, rightly
    from reap.core.rounds import finding_variants as compared

    ran = {
        "ch4": set(SMOKE["ch4"]["variants"]),
        "ch5": set(CH5_ARCHS),
        "ch6": set(CH6_APPROACHES),
        "ch7a": {f"{t}/{p}" for t in CH7A_TASKS for p in CH7A_PIPELINES},
        "ch7b": {f"{p}/{m}" for p, m in CH7B_RUNS},
    }
    left_out = {f.id for f in thesis_findings() if not set(compared(f)) <= ran[f.chapter]}
    assert all(f["verdict"] == "not_run" for f in findings if f["id"] in left_out)
    built = [f for f in findings if f.get("note") != "no failures to classify" and f["id"] not in left_out]
    assert {f["chapter"] for f in built} >= {"ch4", "ch5", "ch6", "ch7b"}, [f["id"] for f in built]
    assert all(f["verdict"] != "not_run" for f in built)
    for f in built:  # each verdict says what it rests on
        assert {"test", "interval", "n_seeds", "n_scenes", "n_needed", "n_needed_text"} <= set(f), f["id"]
        assert f["test"] and f["interval"] and f["n_seeds"] >= 1 and f["n_scenes"] >= 1, f
    # the smoke profile's handful of scenes can never decide a finding
    small = [f for f in built if f["n_scenes"] < 6]
    assert small and all(f["verdict"] == "unresolved" for f in small), [(f["id"], f["verdict"]) for f in small]
    report = (results / "report.md").read_text()
    assert report.index("## Findings") < report.index("## Chapter 4")


def check_chapter_6(results: Path) -> None:
    """Chapter 6's commands' outputs in a smoke run: each approach met the same trials, each
    failure has a cause, the visited states, embeddings and diagnoses are whole, and Table
    6.2 names the thesis's flags and numbers."""
    import numpy as np

    trials = SMOKE["ch6"]["eval"]["trials"]
    sizes = set()
    for approach in CH6_APPROACHES:
        run = results / "ch6" / approach / "seed0"
        record = json.loads((run / "eval.json").read_text())
        assert record["trials"] == trials == len(record["cluster_sizes"]), approach
        sizes.add(tuple(record["cluster_sizes"]))
        assert sum(record["causes"].values()) == trials - sum(record["successes"]), approach
        assert record["inference_ms_batch1"] > 0 and record["parameters"]["total"] > 0, approach
        visited = np.load(run / "visited.npz")
        assert list(visited["trial_index"]) == list(range(trials)), approach
        assert visited["prediction"].shape == visited["target_rel"].shape, approach
        assert len(visited["step"]) == len(visited["tcp"]) and visited["step"][0] == 0, approach
        log = (results / "logs" / "ch6_evaluate" / f"{approach}-seed0-round0.log").read_text()
        assert f"ch6-evaluate {approach} seed 0: success" in log, approach
    assert len(sizes) == 1, sizes  # the same clusters for every approach
    assert "held-out AP@0.5" in (results / "logs" / "ch6_train_detector" / "seed0.log").read_text()
    embeddings = np.load(results / "ch6" / "vq-rec" / "seed0" / "embeddings.npz")
    assert embeddings["embeddings"].shape[1] == 14 * 21 * 10 and str(embeddings["variant"]) == "vq-rec"
    md = (results / "ch6" / "table_6_2.md").read_text()
    for approach, thesis, flags in (
        ("yolo-vs", "0.78", "N/A | N/A"), ("cnn-c2f", "0.84", "No | No"),
        ("vq-norec", "0.90", "Yes | No"), ("vq-rec", "1.00", "Yes | Yes"),
    ):  # fmt: skip
        row = next(line for line in md.splitlines() if line.startswith(f"| {approach} |"))
        assert row.startswith(f"| {approach} | {flags} |") and f"| {thesis} |" in row, row
    assert (results / "ch6" / "table_6_2.csv").read_text().splitlines()[0].startswith("approach,")
    for approach in CH6_LEARNED:
        diagnosis = json.loads((results / "ch6" / approach / "seed0" / "diagnosis.json").read_text())
        offline = diagnosis["offline"]
        assert diagnosis["variant"] == approach and offline["n_windows"] > 0
        assert sum(b["n"] for b in offline["descending"]) == offline["n_windows"]
        assert np.isfinite(offline["reliance"]["z_reading_mm_per_10mm"])
        assert [t["index"] for t in diagnosis["closed_loop"]["trials"]] == list(range(trials))


@pytest.mark.e2e
def test_chapter_6s_commands_write_whole_records(e2e_run):
    root, _, result = e2e_run
    assert result.returncode == 0, result.stdout[-8000:]
    check_chapter_6(root / "results")


@pytest.mark.e2e
def test_every_number_traces_to_its_runs(e2e_run):
    root, args, result = e2e_run
    assert result.returncode == 0, result.stdout[-8000:]
    from reap.core.provenance import code_hash

    results = root / "results"
    tables = (
        ("ch4", "table_4_2"), ("ch5", "table_5_1"), ("ch6", "table_6_2"), ("ch7a", "table_7_1"), ("ch7b", "table_7_2")
    )  # fmt: skip
    for chapter, table in tables:
        prov = json.loads((results / chapter / f"{table}.provenance.json").read_text())
        assert prov["one_commit_and_code"] and prov["code_hashes"] == [code_hash(chapter)], (table, prov["code_hashes"])
        for entries in prov["rows"].values():
            for entry in entries:
                assert entry["eval_run"]["config_hash"]
                # every evaluation of a trained model is an MLflow run (the scripted expert's is not)
                assert entry["eval_run"]["mlflow_run_id"] or not entry["models"], entry
                for path, sha in entry["eval_run"]["inputs"].get("model", {}).items():
                    assert len(sha) == 64 and (root / path).is_file()
                if entry["models"]:  # a trained model: its training's data is hashed too
                    assert entry["train_run"]["inputs"]["train"], entry
    report = (results / "report.md").read_text()
    assert report.count("Every result was made by the code of the current tree.") == len(tables)  # one per table
    assert "Warning" not in report.split("## Chapters")[0]


def _strip_timings(tree):
    if isinstance(tree, dict):
        return {k: _strip_timings(v) for k, v in tree.items() if not TIMING_KEYS.search(k)}
    if isinstance(tree, list):
        return [_strip_timings(v) for v in tree]
    return tree


def _run_record(run_dir):
    """A trained run's metrics, outcomes and weights, to compare two trainings of it."""
    records = {n: json.loads((run_dir / n).read_text()) for n in ("eval.json", "train_metrics.json")}
    return records, torch.load(run_dir / "model.pt", weights_only=True)["state_dict"]


@pytest.mark.e2e
def test_a_missing_checkpoint_is_named_and_restored_to_the_same_weights_and_metrics(e2e_run):
    # What a killed forced retrain leaves behind: the report names the missing model and the
    # command that restores it; that command retrains it, and the same config and seed give
    # the same weights, metrics and outcomes (on the CPU).
    root, args, result = e2e_run
    assert result.returncode == 0, result.stdout[-8000:]
    # A chapter-5 row: its retraining reruns one evaluation and chapter 5's tables and figures
    # (a chapter-4 one would also rerun the decide checkpoint and the bundle it re-merges).
    run_dir = root / "results" / "ch5" / "ConvVEDense" / "seed0"
    model = run_dir / "model.pt"
    before, weights_before = _run_record(run_dir)
    model.unlink()
    refreshed = run_snakemake(*args, "--forcerun", "results/report.md", "--", "results/report.md", cwd=root)
    assert refreshed.returncode == 0, refreshed.stdout[-4000:]
    report = (root / "results" / "report.md").read_text()
    assert "**Missing checkpoints:** 1 models" in report and "Warning" in report
    restore = re.search(r"Restore them: `snakemake ([^`]+)`", report).group(1).split()
    rerun = run_snakemake(*restore[:2], *args[2:], *restore[2:], cwd=root, timeout=1800)
    assert rerun.returncode == 0, rerun.stdout[-4000:]
    assert job_counts(rerun.stdout)["ch5_train"] == 1, rerun.stdout[-4000:]
    assert model.is_file() and "Missing checkpoints" not in (root / "results" / "report.md").read_text()
    after, weights_after = _run_record(run_dir)
    # The checkpoint keeps its training run's record, MLflow run id included, so its bytes
    # (and the sha256 the evaluation records) differ between two trainings; the weights,
    # metrics and outcomes must not.
    key = str(model.relative_to(root))
    for record in (before, after):
        assert record["eval.json"]["provenance"]["inputs"]["model"].pop(key)
        for evaluation_round in record["eval.json"].get("rounds", []):  # each round's own record of it
            assert evaluation_round["provenance"]["inputs"]["model"].pop(key)
    assert _strip_timings(after) == _strip_timings(before)
    assert weights_before.keys() == weights_after.keys()
    assert all(torch.equal(weights_before[k], weights_after[k]) for k in weights_before)


@pytest.fixture(scope="module")
def snakemake_report(e2e_run):
    """`snakemake --report report.zip` on the smoke run, built once for the tests that read it."""
    root, args, result = e2e_run
    assert result.returncode == 0, result.stdout[-8000:]
    built = run_snakemake(*args, "--report", "report.zip", cwd=root, timeout=600)
    assert built.returncode == 0, built.stdout[-4000:]
    return root / "report.zip"


@pytest.mark.e2e
def test_snakemake_report_files_every_table_and_figure(snakemake_report):
    import zipfile

    with zipfile.ZipFile(snakemake_report) as archive:
        names = "\n".join(archive.namelist())
    for stem in (
        "table_4_2.csv",
        "fig_4_5.png",
        "table_5_1.csv",
        "fig_5_9.png",
        "table_6_2.csv",
        "fig_6_10.png",
        "table_7_1.csv",
        "fig_7_9.png",
        "findings.md",
    ):
        assert stem in names, stem


# ----------------------------------------------------------------------------------------
# A run killed at any moment resumes with README's own commands (`snakemake --unlock`, then the
# same command) and ends as the uninterrupted run did.  The e2e run is the reference: one
# chapter-4 variant's chain (its tuning study, training, evaluation rounds, bundle, tables,
# findings, report) is made to rerun in a copy, and the copy's DAG is killed with SIGKILL to its
# whole process group while each kind of job runs, a moment read from the job's own log.
# ----------------------------------------------------------------------------------------

KILL_VARIANT = "random_expert-full-gray"  # the smoke profile bundles its seed 0
# (rule, its job's log, what the log shows once the job is at work: a study's trial training, a
# training, the rollouts, the export's imports done)
KILL_MOMENTS = (
    ("ch4_tune", f"{KILL_VARIANT}.log", "random_vae:"),
    ("ch4_train", f"{KILL_VARIANT}-seed0.log", "random_vae:"),
    ("ch4_evaluate", f"{KILL_VARIANT}-seed0-round0.log", f"eval {KILL_VARIANT} s0:"),
    ("bundle_export", f"ch4-{KILL_VARIANT}-seed0.log", "pybullet build time"),
)


def _comparable_outputs(root):
    """Every training record, evaluation, table, finding and bundle weights digest of a run, less
    what differs between two runs of one job: timings, run ids, and the checkpoint's bytes
    (its training record carries the run id), recorded as the evaluations' input hash."""
    import hashlib

    results = root / "results"
    out = {}
    for path in sorted(results.glob("ch*/**/train_metrics.json")) + sorted(results.glob("ch*/**/eval.json")):
        record = json.loads(path.read_text())
        record.pop("provenance", None)
        record.pop("rounds", None)
        out[str(path.relative_to(results))] = _strip_timings(record)
    for path in sorted(results.glob("ch*/table_*.csv")):  # the tables, their timing columns aside
        rows = list(csv.reader(path.read_text().splitlines()))
        keep = [i for i, name in enumerate(rows[0]) if not TIMING_KEYS.search(name)]
        out[str(path.relative_to(results))] = [[row[i] for i in keep if i < len(row)] for row in rows]
    out["findings.md"] = (results / "findings.md").read_text()
    findings = json.loads((results / "findings.json").read_text())
    out["findings.json"] = _strip_timings(findings)
    for path in sorted(results.glob("bundles/**/*.onnx")):
        out[str(path.relative_to(results))] = hashlib.sha256(path.read_bytes()).hexdigest()
    return out


def _wait_for_log(proc, log, started, marker, timeout=900):
    """Until the job's log, written since ``started``, shows ``marker`` (False if the run ends first)."""
    import time

    deadline = time.time() + timeout
    while time.time() < deadline and proc.poll() is None:
        if log.is_file() and log.stat().st_mtime >= started and marker in log.read_text(errors="replace"):
            return True
        time.sleep(0.2)
    return False


def _copy_to_redo(root, run):
    """A copy of the e2e run at ``run`` less the variant's chain, and the outputs to compare."""
    import shutil

    reference = _comparable_outputs(root)
    shutil.copytree(root, run, symlinks=True)
    results = run / "results"
    # The chain to redo: the variant's study (its tuned.yaml and the studies' database) and its
    # seed-0 model, a target of `all` (a missing tuned.yaml alone reads as a deleted intermediate),
    # so the plain command reruns the study, the training and everything that depends on them.
    lost = [
        results / "ch4" / KILL_VARIANT / name for name in ("tuned.yaml", "seed0/model.pt", "seed0/train_metrics.json")
    ]
    for path in [*results.glob("optuna.db*"), *lost]:
        path.unlink()
    return reference


def _kill_and_resume(run, args, reference):
    """The kill scenario above on the copy at ``run``: what the test checks."""
    import signal
    import subprocess
    import time

    from conftest import tool_env

    results = run / "results"
    tune_env = {"REAP_TUNE_GRACE_S": "3", "REAP_TUNE_HEARTBEAT_S": "1", "REAP_TUNE_POLL_S": "1"}
    env = {**tool_env(), **tune_env}
    command = [sys.executable, "-m", "snakemake", *args]  # README's command (its default profile)
    scenario = {"run": run, "reference": reference, "killed_during": [], "unlocks": []}
    for rule, log_name, marker in KILL_MOMENTS:
        log = results / "logs" / rule / log_name
        started = time.time()
        proc = subprocess.Popen(
            command, cwd=run, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT, start_new_session=True
        )
        reached = _wait_for_log(proc, log, started, marker)
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=60)
        if not reached:
            return scenario  # the test names the job the run ended before
        scenario["killed_during"].append(rule)
        scenario["unlocks"].append(run_snakemake(*args, "--unlock", cwd=run, env_extra=tune_env))
    # a hung run fails the test, not CI's clock
    scenario["final"] = run_snakemake(*args, cwd=run, env_extra=tune_env, timeout=1800)
    return scenario


KILL_TEST = "test_a_run_killed_at_any_moment_resumes_with_readmes_commands_to_the_same_outputs"


@pytest.fixture(scope="module", autouse=True)
def kill_scenario(request, tmp_path_factory):
    """The kill scenario, started in a thread as soon as the smoke run is done, when the kill
    test is selected: its chain runs one job at a time, so the restore, report and browser
    tests use the other core meanwhile instead of running after it.  The copy is made here,
    before any of them touches the run."""
    import concurrent.futures

    selected = any(item.originalname == KILL_TEST and item.module is request.module for item in request.session.items)
    if not selected:
        yield None
        return
    root, args, result = request.getfixturevalue("e2e_run")
    if result.returncode != 0:
        yield None  # test_smoke_dag_end_to_end reports why
        return
    run = tmp_path_factory.mktemp("killed") / "run"
    reference = _copy_to_redo(root, run)
    with concurrent.futures.ThreadPoolExecutor(max_workers=1) as pool:
        yield pool.submit(_kill_and_resume, run, args, reference)


@pytest.mark.e2e
def test_a_run_killed_at_any_moment_resumes_with_readmes_commands_to_the_same_outputs(e2e_run, kill_scenario):
    root, args, result = e2e_run
    assert result.returncode == 0, result.stdout[-8000:]
    scenario = kill_scenario.result(timeout=3600)
    killed_during = scenario["killed_during"]
    assert killed_during == [rule for rule, _, _ in KILL_MOMENTS], (
        f"the run ended before {KILL_MOMENTS[len(killed_during)][0]} started"
    )
    for unlock in scenario["unlocks"]:
        assert unlock.returncode == 0, unlock.stdout[-3000:]
    final = scenario["final"]
    assert final.returncode == 0, final.stdout[-8000:]
    assert "Using workflow specific profile profiles/default" in final.stdout
    reference, results = scenario["reference"], scenario["run"] / "results"
    resumed = _comparable_outputs(scenario["run"])
    assert resumed.keys() == reference.keys()
    differ = [k for k in reference if resumed[k] != reference[k]]
    assert not differ, differ

    # One current MLflow run per job; none left RUNNING.
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=f"sqlite:///{results / 'mlflow.db'}")
    experiments = [e.experiment_id for e in client.search_experiments()]
    runs = client.search_runs(experiments, max_results=50000)
    assert not [r.info.run_name for r in runs if r.info.status == "RUNNING"]
    current: dict[str, int] = {}
    for r in runs:
        if r.data.tags.get("reap.current") == "true":
            key = (r.data.tags["chapter"], r.data.tags["reap.job_key"])
            current[key] = current.get(key, 0) + 1
    assert current and all(n == 1 for n in current.values()), {k: n for k, n in current.items() if n > 1}
    # the variant's study: the reference run's, the killed one (ended KILLED, superseded), the resumed one
    redone = [r for r in runs if r.data.tags.get("variant") == KILL_VARIANT and r.data.tags.get("job") == "tune"]
    assert len(redone) >= 3 and sum(r.data.tags.get("reap.current") == "true" for r in redone) == 1
    killed = [r for r in redone if r.info.status == "KILLED"]
    assert killed and all(r.data.tags.get("reap.superseded_by") for r in killed), [r.info.status for r in redone]


# ----------------------------------------------------------------------------------------
# The report and the MLflow UI as a reader sees them: Debian's Chromium (.ci/services/chromium.sh),
# driven by Playwright, on the smoke run. Screenshots land in the run's results/screenshots/.
# ----------------------------------------------------------------------------------------

BROWSER_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
                "--disable-component-update", "--disable-sync"]  # fmt: skip


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for_text(page, text: str, timeout_ms: int = 120_000) -> None:
    """Until the page's text holds ``text``: the MLflow UI fetches its runs after it renders,
    slowly on a loaded machine, so a fixed pause would make the test flaky.  On timeout the
    assertion after it names what the page showed."""
    try:
        page.wait_for_function("t => document.body.innerText.includes(t)", arg=text, timeout=timeout_ms)
    except Exception:  # playwright's TimeoutError: the caller's assertion reports the page
        pass


def _report_files(page, home: str) -> dict[str, str]:
    """{file: its caption} of every result the report's menu lists.  The menu is the sidebar
    below the breadcrumb (`nav + div`): on the home page the categories follow the "Results"
    heading; a category lists its subcategories as links, or its files as a table whose rows
    each have an information button that shows the file's caption."""
    menu = "nav + div"
    files: dict[str, str] = {}

    def open_menu(path):
        page.goto(home)
        page.wait_for_timeout(500)
        for step in path:
            page.locator(f"{menu} li a", has=page.get_by_text(step, exact=True)).first.click()
            page.wait_for_timeout(300)

    def visit(path):
        open_menu(path)
        subcategories = [t.strip() for t in page.locator(f"{menu} ul li a span").all_text_contents()]
        listed = [t.strip() for t in page.locator(f"{menu} table tbody tr td:first-child").all_text_contents()]
        for item in listed:
            open_menu(path)
            cell = page.locator("td:first-child", has_text=re.compile(f"^\\s*{re.escape(item)}\\s*$"))
            row = page.locator(f"{menu} table tbody tr").filter(has=cell).first
            row.locator("a[iconname=information-circle]").click()
            page.wait_for_timeout(200)
            files[item] = page.locator(f"{menu} .prose").first.inner_text()
        for subcategory in subcategories:
            visit([*path, subcategory])

    open_menu([])
    entries = page.eval_on_selector_all(
        f"{menu} ul li", "els => els.map(e => [e.textContent.trim(), e.classList.contains('uppercase')])"
    )
    headings = [i for i, (text, heading) in enumerate(entries) if heading]
    results = next(i for i in headings if entries[i][0].lower() == "results")
    following = [i for i in headings if i > results]
    for text, _ in entries[results + 1 : following[0] if following else len(entries)]:
        visit([text])
    return files


@pytest.mark.e2e
def test_the_report_and_the_mlflow_ui_in_a_browser(e2e_run, snakemake_report, tmp_path):
    import subprocess
    import time
    import urllib.request
    import zipfile

    from conftest import start_service

    chromium = start_service("chromium", tmp_path)["CHROMIUM"]
    from playwright.sync_api import sync_playwright

    root, args, result = e2e_run
    assert result.returncode == 0, result.stdout[-8000:]
    shots = root / "results" / "screenshots"
    shots.mkdir(exist_ok=True)
    with zipfile.ZipFile(snakemake_report) as archive:
        archive.extractall(tmp_path / "report")
    (report_html,) = (tmp_path / "report").glob("*/report.html")
    plain = lambda text: " ".join(re.sub(r"[`*_|]", "", text).split())  # noqa: E731 - rst markup aside
    captions = {p.stem: plain(p.read_text())[:30] for p in (root / "workflow" / "report").glob("*.rst")}

    port = _free_port()
    server = subprocess.Popen(
        [sys.executable, "-m", "mlflow", "server", "--backend-store-uri", f"sqlite:///{root / 'results' / 'mlflow.db'}",
         "--host", "127.0.0.1", "--port", str(port), "--workers", "1"],
        stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT, start_new_session=True,
    )  # fmt: skip
    try:
        url = f"http://127.0.0.1:{port}"
        deadline = time.time() + 180
        while time.time() < deadline:
            try:
                urllib.request.urlopen(url, timeout=2)
                break
            except OSError:
                time.sleep(1)
        import mlflow

        mlflow.set_tracking_uri(url)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=chromium, args=BROWSER_ARGS)
            page = browser.new_page(viewport={"width": 1500, "height": 950})
            # The Snakemake report: every table and figure of every chapter, each with its caption.
            page.goto(report_html.as_uri())
            page.wait_for_timeout(1500)
            page.screenshot(path=str(shots / "report-home.png"))
            files = _report_files(page, report_html.as_uri())
            page.screenshot(path=str(shots / "report-results.png"))
            listed = {Path(f).stem for f in files}
            for stem in ("table_4_2", "fig_4_5", "table_5_1", "fig_5_9", "table_6_2", "fig_6_10", "table_7_1",
                         "fig_7_9", "table_7_2", "fig_7_11", "findings"):  # fmt: skip
                assert stem in listed, (stem, sorted(listed))
            for name, caption in files.items():
                stem = Path(name).stem
                if stem in captions:
                    assert captions[stem] in plain(caption), (name, caption[:200])
            # The MLflow UI: each chapter's experiment, its runs with their success, two runs compared.
            page.goto(f"{url}/#/experiments")
            wait_for_text(page, "reap-ch7b")
            text = page.inner_text("body")
            assert all(f"reap-{ch}" in text for ch in ("ch4", "ch5", "ch6", "ch7a", "ch7b")), text[:2000]
            page.screenshot(path=str(shots / "mlflow-experiments.png"))
            experiment = mlflow.get_experiment_by_name("reap-ch5")
            evals = mlflow.search_runs(
                experiment_ids=[experiment.experiment_id],
                filter_string="tags.job = 'eval' and tags.`reap.current` = 'true'", output_format="list",
            )  # fmt: skip
            first, second = evals[:2]
            page.goto(f"{url}/#/experiments/{experiment.experiment_id}/runs/{first.info.run_id}")
            wait_for_text(page, "success_rate")
            page.screenshot(path=str(shots / "mlflow-run.png"))
            assert "success_rate" in page.inner_text("body")
            ids = json.dumps([first.info.run_id, second.info.run_id])
            page.goto(f"{url}/#/compare-runs?runs={ids}&experiments={json.dumps([experiment.experiment_id])}")
            wait_for_text(page, "Comparing 2 Runs")
            wait_for_text(page, "success_rate")
            text = page.inner_text("body")
            assert "Comparing 2 Runs" in text and "success_rate" in text, text[:2000]
            assert first.info.run_name in text and second.info.run_name in text
            page.screenshot(path=str(shots / "mlflow-compare.png"), full_page=True)
            browser.close()
    finally:
        os.killpg(server.pid, 15)
        server.wait(timeout=60)
    print("screenshots:", sorted(p.name for p in shots.glob("*.png")))
