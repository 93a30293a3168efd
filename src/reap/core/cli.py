"""What the chapters' `reap chN-*` subcommands share: the summary line every job ends with,
and the arguments and summary of a tune subcommand."""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable


def say(text: str) -> None:
    """One line on stderr, so a Snakemake log shows at a glance what a job did."""
    print(text, file=sys.stderr, flush=True)


def add_tune_arguments(parser, *, spec_help: str, space_help: str, tune_help: str, variants=None) -> None:
    """--variant, --spec, --space, --tune and --out with --summary-dir, or --worker-out (the
    data arguments are the chapter's)."""
    parser.add_argument("--variant", required=True, choices=variants)
    parser.add_argument("--spec", required=True, help=spec_help)
    parser.add_argument("--space", required=True, help=space_help)
    parser.add_argument("--tune", required=True, help=tune_help)
    parser.add_argument("--out", help="tuned.yaml (with --summary-dir: the study's own job)")
    parser.add_argument("--summary-dir")
    parser.add_argument(
        "--worker-out",
        help="instead of --out: run trials as one of several workers of the study and write this marker only",
    )


def run_tune(args, tune: Callable[..., dict], command: str, *, digits: int = 5, **data) -> dict:
    """Run a chapter's ``tune(variant=, spec=, space=, tune_cfg=, out_yaml=, summary_dir=, **data)``
    from parsed arguments, then say what the study found."""
    if bool(args.worker_out) == bool(args.out and args.summary_dir):
        raise SystemExit(f"{command}: give --out and --summary-dir, or --worker-out alone")
    started = time.perf_counter()
    tuned = tune(
        variant=args.variant,
        spec=json.loads(args.spec),
        space=json.loads(args.space),
        tune_cfg={**json.loads(args.tune), "worker_out": args.worker_out},
        out_yaml=args.out,
        summary_dir=args.summary_dir,
        **data,
    )
    elapsed = time.perf_counter() - started
    if args.worker_out:
        say(f"{command} {args.variant}: {tuned['trials_run']} trials run by this worker ({elapsed:.1f} s)")
        return tuned
    say(
        f"{command} {args.variant}: best {tuned['objective']} {tuned['best_value']:.{digits}g} with {tuned['params']}"
        f" ({tuned['study']}, {elapsed:.1f} s) -> {args.out}"
    )
    return tuned
