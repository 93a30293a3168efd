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


def chapter(name: str):
    """The chapter package ``reap.<name>`` (its title, summary and captions)."""
    return importlib.import_module(f"reap.{name}")


def submodule(name: str, part: str):
    return importlib.import_module(f"reap.{name}.{part}")


def semantic_checks() -> list:
    from reap.bundle.config import semantic_errors as bundle_errors

    return [submodule(name, "config").semantic_errors for name in CHAPTERS] + [bundle_errors]


def load_and_validate(config: Mapping, schema_path: str | Path) -> dict:
    """The config checked against the schema and every chapter's cross-key checks."""
    return core_config.load_and_validate(config, schema_path, semantic_checks())


def load_config_file(path: str | Path, schema_path: str | Path) -> dict:
    return core_config.load_config_file(path, schema_path, semantic_checks())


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
