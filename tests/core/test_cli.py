"""Subcommands declared as data: what `arg` makes required, and what `register` adds to a parser."""

from __future__ import annotations

import argparse

import pytest

from reap.core.cli import FIGURE_FILES, TUNED, arg, command, figure_files, keywords, register


def _parser(*commands) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="reap")
    register(parser.add_subparsers(dest="command", required=True), commands)
    return parser


def test_an_option_without_a_default_is_required_and_groups_are_flattened():
    run = lambda args: None
    parser = _parser(
        command(
            "ch0-draw", "a figure", run, arg("--seed", type=int), arg("--steps", type=int, nargs="+", default=[1]),
            TUNED, FIGURE_FILES, figure_files("seq"), arg("extra", nargs="*"),
        )
    )  # fmt: skip
    args = parser.parse_args(["ch0-draw", "--seed", "3", "--out-png", "a.png", "--out-pdf", "a.pdf"] +
                             ["--out-seq-png", "b.png", "--out-seq-pdf", "b.pdf", "x"])  # fmt: skip
    assert (args.command, args.seed, args.steps, args.tuned, args.out_seq_pdf, args.extra) == (
        "ch0-draw", 3, [1], None, "b.pdf", ["x"],
    )  # fmt: skip
    assert args.func is run
    with pytest.raises(SystemExit):  # --seed is required: a rule that forgets it fails before it runs
        parser.parse_args(["ch0-draw", "--out-png", "a.png", "--out-pdf", "a.pdf"])
    assert keywords(args, "seed", "tuned") == {"seed": 3, "tuned": None}


def test_every_chapter_declares_its_subcommands_and_their_names_are_unique():
    from reap.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    names = list(sub.choices)
    assert len(names) == len(set(names))
    for chapter in ("ch4", "ch5", "ch6", "ch7a", "ch7b", "bundle"):
        assert any(n.startswith(f"{chapter}-") for n in names), chapter
