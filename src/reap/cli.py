"""The one command-line entry point that every Snakemake rule calls: `reap <subcommand>`."""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import sys

from reap import chapters
from reap.bundle import cli as bundle_cli
from reap.core.cli import arg, command, keywords, register


def _report(args) -> None:
    chapters.build_report(args.inputs, args.out)


def _findings(args) -> None:
    rows = chapters.build_findings(args.evals, args.out_json, args.out_md, ch6_envelope=args.ch6_envelope)
    from reap.core.findings import VERDICTS

    counts = {v: sum(r["verdict"] == v for r in rows) for v in VERDICTS}
    causes = f"; chapter 6's failure causes against {args.ch6_envelope}" if args.ch6_envelope else ""
    print(f"findings: {counts}{causes} -> {args.out_json}", file=sys.stderr)


def _provenance(args) -> None:
    from reap.core.provenance import write_table_provenance

    prov = write_table_provenance(args.table, args.chapter, args.evals, args.out)
    state = "one commit and code hash" if prov["one_commit_and_code"] else f"commits {prov['commits']}"
    print(f"provenance of {args.table}: {len(args.evals)} evaluations, {state} -> {args.out}", file=sys.stderr)


def _merge_rounds(args) -> None:
    merged = chapters.merge_rounds(args.chapter, args.rounds, args.out)
    rate = merged.get("success_rate")
    print(f"{args.chapter} {merged['variant']} seed {merged['seed']}: {len(args.rounds)} rounds, "
          f"{len(merged['successes'])} scenes, success {rate} -> {args.out}", file=sys.stderr)  # fmt: skip


def _decide(args) -> None:
    decision = chapters.decide(args.chapter, args.round, json.loads(args.plan), args.rounds, args.previous, args.out)
    print(f"{args.chapter} after round {args.round}: open {decision['open'] or 'none'}; next round for "
          f"{decision['next_variants'] or 'no variant'} -> {args.out}", file=sys.stderr)  # fmt: skip


def _plan(args) -> None:
    from reap.core import plan

    result = plan.plan(
        plan.read_benchmarks(args.benchmarks),
        plan.load_findings(args.findings),
        cores=args.cores,
        thesis_trials=chapters.thesis_trials(),
    )
    text = plan.render(result)
    print(text)
    if args.out:
        from reap.core.io import atomic_write_text

        atomic_write_text(args.out, text)


def _stopping_simulation(args) -> None:
    from reap.core import stopping
    from reap.core.io import atomic_write_text

    design = stopping.Design(round_scenes=args.round_scenes, max_rounds=max(args.caps), seeds=args.seeds)
    null = stopping.null_error_table(tuple(args.rates), tuple(args.caps), n_sims=args.simulations, design=design)
    power = stopping.power_table(stopping.STEP_GRID, n_sims=args.simulations, design=design)
    text = stopping.markdown(null, power, design)
    print(text)
    if args.out:
        atomic_write_text(args.out, text)
    if args.readme:
        from reap.core.glance import splice

        splice(args.readme, stopping.readme_block(null, power, design), stopping.BEGIN, stopping.END)


def _glance(args) -> None:
    import datetime

    from reap.core import glance
    from reap.core.io import atomic_write_text
    from reap.core.provenance import git_commit

    commit = args.commit or git_commit()[:7]
    date = args.date or datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d")
    archive = args.findings
    if args.readme:
        archive = glance.archive_findings(args.findings, args.archive, commit, date)
    block = glance.glance_block(
        glance.load_findings(archive), commit=commit, date=date, profile=args.profile, archive=archive
    )
    if args.out:
        atomic_write_text(args.out, block)
    if args.readme:
        glance.splice(args.readme, block)
    print(block)


def _benchmark(args) -> None:
    from reap.core.benchmark import run_benchmarks

    run_benchmarks(chapters.benchmark_cases(), seconds=args.seconds, out=args.out)


def _device_check(args) -> None:
    """`reap device-check` (reap.core.device_check): each chapter's training on the device,
    then a bundle trained there and replayed on the CPU; exits 1 if a check fails."""
    import tempfile

    from reap.bundle.device_check import bundle_replay
    from reap.core import device_check
    from reap.core.device import describe, resolve_device
    from reap.core.io import atomic_write_text

    config = chapters.load_profile(args.profile)
    device = resolve_device(args.device)
    training = [
        device_check.check_training(case, device, args.steps, args.seconds) for case in chapters.training_cases(config)
    ]
    bundle = None
    if not args.no_bundle:
        with tempfile.TemporaryDirectory(prefix="reap-device-check.") as workdir:
            bundle = bundle_replay(config, device, args.steps, workdir)
    result = {
        "device": describe(device),
        "profile": str(args.profile),
        "steps": args.steps,
        "training": training,
        "bundle": bundle,
        "ok": all(r["ok"] for r in training) and (bundle is None or bundle["ok"]),
    }
    if args.out:
        atomic_write_text(args.out, json.dumps(result, indent=2) + "\n")
    print(device_check.render(result), end="")
    if not result["ok"]:
        raise SystemExit(1)


def _mlflow_server(args) -> None:
    from reap.core.tracking.server import serve

    serve(
        **keywords(args, "backend_store_uri", "artifacts_destination", "host", "port", "workers"),
        extra=args.mlflow_args,
    )


def _commands() -> tuple:
    """The subcommands that are no chapter's: the MLflow server, the report, the findings,
    a table's provenance and the benchmark."""
    from reap.core.tracking.server import DEFAULT_ARTIFACTS, DEFAULT_BACKEND

    return (
        command(
            "mlflow-server",
            "an MLflow tracking server for jobs on many machines (they log to MLFLOW_TRACKING_URI=http://HOST:PORT)",
            _mlflow_server,
            arg(
                "--backend-store-uri", default=DEFAULT_BACKEND, help="sqlite:///FILE or postgresql://USER@HOST:PORT/DB"
            ),
            arg("--artifacts-destination", default=DEFAULT_ARTIFACTS, help="folder (or URI) the artifacts go to"),
            arg("--host", default="127.0.0.1", help="0.0.0.0 to serve the cluster's nodes (see --allowed-hosts)"),
            arg("--port", type=int, default=5000),
            arg("--workers", type=int, default=2),
            arg("mlflow_args", nargs="*", help="after --: more `mlflow server` options, e.g. --allowed-hosts"),
        ),
        command(
            "report",
            "gather tables and figures into one report",
            _report,
            arg("--inputs", nargs="+"),
            arg("--out"),
        ),
        command(
            "findings",
            "test each thesis finding on the evaluations (paired tests)",
            _findings,
            arg("--evals", nargs="+", help="eval.json files of every chapter"),
            arg("--out-json"),
            arg("--out-md"),
            arg(
                "--ch6-envelope",
                default=None,
                help="chapter 6's envelope.json: its eval records' failure causes are re-read against its tolerances",
            ),
        ),
        command(
            "merge-rounds",
            "a model's eval.json from its evaluation rounds (reap.core.rounds)",
            _merge_rounds,
            arg("--chapter", choices=chapters.CHAPTERS),
            arg("--rounds", nargs="+", help="the model's round records, round 0 first"),
            arg("--out"),
        ),
        command(
            "decide",
            "after a round: each open finding's confidence sequence, and the variants of the next round",
            _decide,
            arg("--chapter", choices=chapters.CHAPTERS),
            arg("--round", type=int),
            arg("--plan", help="the chapter's round plan, as JSON"),
            arg("--rounds", nargs="+", help="every round record so far of the variants read after this round"),
            arg("--previous", default=None, help="the decision after the round before"),
            arg("--out"),
        ),
        command(
            "provenance",
            "a table's <table>.provenance.json: the runs behind each row",
            _provenance,
            arg("--chapter", help="chapter package of the table (ch4, ch5, ...)"),
            arg("--table", help="the table's name, e.g. table_4_2"),
            arg("--evals", nargs="+", help="the table's eval.json files"),
            arg("--out"),
        ),
        command(
            "plan",
            "the run's cost per chapter, and the rounds and minutes each open finding needs",
            _plan,
            arg("--benchmarks", default="results/benchmarks", help="Snakemake's benchmark folders"),
            arg("--findings", default="results/findings.json"),
            arg("--cores", type=int, default=os.cpu_count() or 1, help="cores the remaining jobs would share"),
            arg("--out", default=None, help="also write the plan (Markdown) here"),
        ),
        command(
            "glance",
            "results at a glance: one line per finding, from a run's findings.json (README's block)",
            _glance,
            arg("--findings", default="results/findings.json"),
            arg("--out", default=None, help="write the block here (results/glance.md)"),
            arg("--readme", default=None, help="also put the block into this README, archiving the findings.json"),
            arg("--archive", default="docs/runs", help="where --readme archives the run's findings.json"),
            arg("--profile", default="default", help="the profile the run used, for the stamp"),
            arg("--commit", default=None, help="the run's commit (default: HEAD)"),
            arg("--date", default=None, help="the run's date, YYYY-MM-DD (default: today, UTC)"),
        ),
        command(
            "stopping-simulation",
            "type-I error and power of the rounds' stopping rule against the fixed design, by simulation",
            _stopping_simulation,
            arg("--simulations", type=int, default=2000, help="simulated comparisons per setting"),
            arg("--rates", type=float, nargs="+", default=[0.2, 0.5, 0.8], help="success rates of the null settings"),
            arg("--caps", type=int, nargs="+", default=[1, 2, 5, 10], help="caps (rounds) of the null settings"),
            arg("--round-scenes", type=int, default=10),
            arg("--seeds", type=int, default=3),
            arg("--out", default=None, help="also write the tables (Markdown) here"),
            arg("--readme", default=None, help="also put them into this README's stopping-rule block"),
        ),
        command(
            "device-check",
            "each chapter's training on a device (a GPU: bash .ci/gpu), repeated from its seed, and a bundle replayed on the CPU",
            _device_check,
            arg("--device", default="cuda", choices=["cuda", "cpu", "auto"], help="REAP_DEVICE, when set, wins"),
            arg("--profile", default="config/paper.yaml", help="the profile whose models and batch sizes are checked"),
            arg("--steps", type=int, default=3, help="optimiser steps per case, and for the bundle's model"),
            arg("--seconds", type=float, default=5.0, help="time spent measuring each case's throughput"),
            arg("--no-bundle", action="store_true", default=False, help="skip the bundle's export and replay"),
            arg("--out", default=None, help="also write the result as JSON here"),
        ),
        command(
            "benchmark",
            "simulator, render, training and inference speed",
            _benchmark,
            arg("--seconds", type=float, default=3.0, help="time spent on each measurement"),
            arg("--out", default=None, help="also write the figures as JSON here"),
        ),
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="reap", description=__doc__)
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True)
    chapters.register_cli(sub)  # each chapter's reap chN-* subcommands
    register(sub, bundle_cli.COMMANDS)  # reap bundle-export, bundle-verify
    register(sub, _commands())
    return parser


def stop_on_sigterm() -> None:
    """Turn SIGTERM (what Snakemake and cluster schedulers send a job they cancel) into
    KeyboardInterrupt, so the job unwinds like an interrupted one: its MLflow run ends
    KILLED instead of staying RUNNING, and no half-written output is left behind."""

    def interrupt(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    signal.signal(signal.SIGTERM, interrupt)


def main(argv: list[str] | None = None) -> int:
    stop_on_sigterm()
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        stream=sys.stderr,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    args.func(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
