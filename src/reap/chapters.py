"""The chapters reap reproduces, gathered in one place.

``reap.core`` knows no chapter and no chapter knows another; this module is where they
meet: the CLI registers each chapter's subcommands, the workflow validates the config
with each chapter's cross-key checks, the benchmark runs each chapter's cases and the
report takes each chapter's title, summary and captions from here.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping, Sequence
from pathlib import Path

from reap.core import cli as core_cli
from reap.core import config as core_config

CHAPTERS = (
    "ch4",
    "ch5",
    "ch6",
    "ch7a",
    "ch7b",
)  # each: subcommands, config checks, benchmarks, tables, findings, report


# The key of each chapter's ``eval`` block that counts its scenes (reap.core.rounds).
ROUND_TRIALS_KEY = {"ch4": "episodes", "ch5": "trials", "ch6": "trials", "ch7a": "episodes", "ch7b": "trials"}


def chapter(name: str):
    """The chapter package ``reap.<name>`` (its title, summary and captions)."""
    return importlib.import_module(f"reap.{name}")


def submodule(name: str, part: str):
    return importlib.import_module(f"reap.{name}.{part}")


def semantic_checks() -> list:
    from reap.bundle.config import semantic_errors as bundle_errors

    return [submodule(name, "config").semantic_errors for name in CHAPTERS] + [bundle_errors, round_errors]


def round_errors(config: Mapping) -> list[str]:
    """Each chapter's ``eval.adaptive`` block against its scenes (reap.core.rounds.config_errors)."""
    from reap.core.rounds import config_errors

    return [e for name in CHAPTERS for e in config_errors(name, config[name]["eval"], ROUND_TRIALS_KEY[name])]


# The mappings of variants (and of per-variant search spaces) a profile may thin out by
# setting an entry to null (reap.core.config.drop_null_entries).
VARIANT_MAPS = (
    "ch4.variants",
    "ch5.variants",
    "ch6.approaches",
    "ch7a.pipelines",
    "ch7b.pipelines",
    "tune.ch5.space",
    "tune.ch6.space",
    "tune.ch7a.space",
)


def load_and_validate(config: Mapping, schema_path: str | Path) -> dict:
    """The config checked against the schema and every chapter's cross-key checks, less the
    variants a profile left out (``VARIANT_MAPS``)."""
    return core_config.load_and_validate(config, schema_path, semantic_checks(), VARIANT_MAPS)


def load_config_file(path: str | Path, schema_path: str | Path) -> dict:
    return core_config.load_config_file(path, schema_path, semantic_checks(), VARIANT_MAPS)


#: the workflow's schema, relative to a checkout's root
SCHEMA = Path("workflow") / "schemas" / "config.schema.yaml"
REPO = Path(__file__).resolve().parents[2]


def load_profile(path: str | Path) -> dict:
    """A profile (config/*.yaml: each holds every key), validated as the workflow validates it,
    against the schema of the checkout it lies in, else this install's."""
    path = Path(path)
    schema = path.resolve().parent.parent / SCHEMA
    return load_config_file(path, schema if schema.exists() else REPO / SCHEMA)


def training_cases(config: Mapping) -> list:
    """Each chapter's device-check case (``training_case`` of its benchmark module) for ``config``."""
    return [submodule(name, "benchmark").training_case(config) for name in CHAPTERS]


def register_cli(subparsers) -> None:
    """Each chapter's ``reap chN-*`` subcommands, as its cli.py declares them (``COMMANDS``)."""
    for name in CHAPTERS:
        core_cli.register(subparsers, submodule(name, "cli").COMMANDS)


def benchmark_cases() -> list:
    from reap.bundle.benchmark import CASES as BUNDLE_CASES
    from reap.core.benchmark import CASES as CORE_CASES

    chapter_cases = [case for name in CHAPTERS for case in submodule(name, "benchmark").CASES]
    return list(CORE_CASES) + chapter_cases + list(BUNDLE_CASES)


def report_chapters() -> dict[str, tuple[str, str]]:
    return {name: (chapter(name).TITLE, chapter(name).SUMMARY) for name in CHAPTERS}


def report_captions() -> dict[str, str]:
    return {stem: text for name in CHAPTERS for stem, text in chapter(name).CAPTIONS.items()}


def build_report(inputs: Sequence[str | Path], out: str | Path) -> str:
    """results/report.md with every chapter's section (see reap.core.report)."""
    from reap.core import report as core_report

    return core_report.build_report(inputs, out, chapters=report_chapters(), captions=report_captions())


def findings() -> list:
    """Every chapter's findings, in chapter order."""
    return [f for name in CHAPTERS for f in submodule(name, "findings").FINDINGS]


def build_findings(
    eval_paths: Sequence[str | Path],
    out_json: str | Path,
    out_md: str | Path,
    *,
    ch6_envelope: str | Path | None = None,
) -> list[dict]:
    """results/findings.{json,md}: every finding tested on ``eval_paths`` (see reap.core.findings).

    ``ch6_envelope``: chapter 6's envelope.json; where given, each chapter-6 record's failure
    causes are re-read against its tolerances (reap.ch6.causes) before they are counted.
    """
    from reap.core.findings import write_findings

    relabel = None
    if ch6_envelope is not None:
        from reap.ch6.causes import load_tolerances, relabel_causes

        tolerances = load_tolerances(ch6_envelope)
        relabel = {"ch6": lambda record: relabel_causes(record, tolerances)}
    return write_findings(findings(), eval_paths, out_json, out_md, relabel=relabel)


def chapter_findings(name: str) -> list:
    return list(submodule(name, "findings").FINDINGS)


def finding_variants(name: str, built: Sequence[str]) -> list[str]:
    """The variants the chapter's paired findings compare where the run builds both sides:
    those whose evaluation may go on beyond the fixed rounds (reap.core.rounds)."""
    from reap.core.rounds import finding_variants as compared

    built = set(built)
    names = {v for f in chapter_findings(name) if (pair := compared(f)) and set(pair) <= built for v in pair}
    return sorted(names)


def thesis_trials() -> dict[str, int]:
    """Each chapter's trials per model in the thesis (its findings module's ``THESIS_TRIALS``)."""
    return {name: int(submodule(name, "findings").THESIS_TRIALS) for name in CHAPTERS}


def merge_rounds(name: str, round_paths: Sequence[str | Path], out: str | Path) -> dict:
    """A model's eval.json from its round records (the chapter's ``records.ROUND_MERGE``)."""
    from reap.core.io import write_json_atomic
    from reap.core.rounds import read_round_records

    records = read_round_records(round_paths)
    merged = submodule(name, "records").ROUND_MERGE.merge(records, source=str(out))
    write_json_atomic(out, merged)
    return merged


def decide(name: str, round_index: int, plan: Mapping, round_paths: Sequence, previous, out) -> dict:
    """The chapter's findings after round ``round_index`` and the variants of the next round."""
    from reap.core import rounds

    successes = rounds.successes_by_variant(rounds.read_round_records(round_paths))
    earlier = rounds.read_decision(previous) if previous else None
    plan = rounds.RoundPlan(**plan)
    decision = rounds.decide_round(chapter_findings(name), successes, plan, int(round_index), previous=earlier)
    rounds.write_decision(out, decision)
    return decision
