"""What the `reap` subcommands share: how a chapter declares them (`command`, `arg`,
`register`), the arguments several take alike, how a subcommand hands its arguments on
(`keywords`, `tuned_spec`), the summary line every job ends with (`say`), and a tune
subcommand's arguments and run (`tune_args`, `run_tune`).

A chapter's cli.py lists its subcommands as ``COMMANDS``, each a `command` with its
arguments (`arg`); `register` adds them to the `reap` parser.  The Snakemake rules call
these names and flags, so a declaration is the contract: a change to one is a change to
workflow/rules/*.smk too.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

# An argument given no default is required: a rule that forgets one fails at parse time,
# before a job has spent anything.
REQUIRED = object()


@dataclass(frozen=True)
class Arg:
    """One argument of a subcommand: argparse's ``add_argument(*flags, **settings)``."""

    flags: tuple[str, ...]
    settings: dict = field(default_factory=dict)


def arg(*flags: str, type=None, default=REQUIRED, **settings) -> Arg:
    """An option (``--name``), required unless it has a ``default``, or a positional.

    ``type``, ``nargs``, ``choices`` and ``help`` are argparse's.
    """
    if type is not None:
        settings["type"] = type
    if default is not REQUIRED:
        settings["default"] = default
    elif flags[0].startswith("-"):  # argparse takes no ``required`` for a positional
        settings["required"] = True
    return Arg(tuple(flags), settings)


@dataclass(frozen=True)
class Command:
    """A `reap` subcommand: its name, its one-line help, what runs it and its arguments."""

    name: str
    help: str
    run: Callable
    args: tuple[Arg, ...]


def command(name: str, help: str, run: Callable, *args: Arg | Iterable[Arg]) -> Command:
    """A subcommand declaration; groups of arguments (``TABLE_FILES``, `tune_args`) may be given whole."""
    flat = []
    for a in args:
        flat.extend([a] if isinstance(a, Arg) else a)
    return Command(name, help, run, tuple(flat))


def register(subparsers, commands: Iterable[Command]) -> None:
    """Add ``commands`` to the `reap` parser, in their order (that of ``reap --help``)."""
    for c in commands:
        parser = subparsers.add_parser(c.name, help=c.help)
        for a in c.args:
            parser.add_argument(*a.flags, **a.settings)
        parser.set_defaults(func=c.run)


# Arguments several chapters' subcommands take alike.
TUNED = arg("--tuned", default=None, help="tuned.yaml whose best parameters override the spec")
TABLE_FILES = (arg("--evals", nargs="+"), arg("--out-csv"), arg("--out-md"))  # a table from eval.json files
# Which round of a model's evaluation a job runs (reap.core.rounds): its index, its first scene,
# and the chapter's round plan (JSON; absent: a single round, the fixed design).
ROUND_ARGS = (
    arg("--round", type=int, default=0, help="index of this round of the evaluation"),
    arg("--first-scene", type=int, default=0, help="the round's first scene (episode, trial) index"),
    arg("--plan", default=None, help="the chapter's round plan, as JSON (reap.core.rounds.RoundPlan)"),
)


def round_plan_arg(args) -> dict | None:
    """The ``--plan`` JSON of ROUND_ARGS, parsed."""
    return json.loads(args.plan) if args.plan else None


def figure_files(name: str = "") -> tuple[Arg, Arg]:
    """--out-png and --out-pdf of a figure; --out-<name>-png and --out-<name>-pdf where a
    subcommand draws several."""
    stem = f"--out-{name}-" if name else "--out-"
    return arg(f"{stem}png"), arg(f"{stem}pdf")


FIGURE_FILES = figure_files()


def keywords(args, *names: str) -> dict:
    """{name: args.<name>}: the options a subcommand hands on unchanged, under their own names."""
    return {name: getattr(args, name) for name in names}


def say(text: str) -> None:
    """One line on stderr, so a Snakemake log shows at a glance what a job did."""
    print(text, file=sys.stderr, flush=True)


def tuned_spec(args, apply: Callable[[dict, dict | None], dict]) -> dict:
    """The ``--spec`` JSON with the best parameters of ``--tuned`` (a tuned.yaml, or none) applied
    by the chapter's ``apply(spec, params)``."""
    from reap.core.tune.stage import load_tuned  # Optuna: only for the subcommands that train

    return apply(json.loads(args.spec), load_tuned(args.tuned))


def tune_args(*, spec_help: str, space_help: str, tune_help: str, variants=None) -> tuple[Arg, ...]:
    """--variant, --spec, --space, --tune and --out with --summary-dir, or --worker-out (the
    data arguments are the chapter's)."""
    return (
        arg("--variant", choices=variants),
        arg("--spec", help=spec_help),
        arg("--space", help=space_help),
        arg("--tune", help=tune_help),
        arg("--out", default=None, help="tuned.yaml (with --summary-dir: the study's own job)"),
        arg("--summary-dir", default=None),
        arg(
            "--worker-out",
            default=None,
            help="instead of --out: run trials as one of several workers of the study and write this marker only",
        ),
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
