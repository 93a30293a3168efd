"""Findings get a verdict from paired tests on the evaluations."""

import json

import pytest

from reap.core.findings import Comparison, MostFailures, Pending, write_findings

KEYS = {"id", "claim", "verdict", "effect", "ci_low", "ci_high", "p_value", "n", "n_needed", "test"}


def _eval(root, chapter, variant, seed, successes, causes=None):
    path = root / chapter / variant / f"seed{seed}" / "eval.json"
    path.parent.mkdir(parents=True)
    record = {"variant": variant, "seed": seed, "successes": successes}
    if causes is not None:
        record["trial_results"] = [{"success": bool(s), "cause": None if s else c} for s, c in zip(successes, causes)]
    path.write_text(json.dumps(record))
    return path


def test_verdicts(tmp_path):
    paths = []
    for seed in range(3):
        paths.append(_eval(tmp_path, "ch9", "good", seed, [1] * 18 + [0] * 2))
        paths.append(_eval(tmp_path, "ch9", "bad", seed, [0] * 16 + [1] * 4))
        paths.append(_eval(tmp_path, "ch9", "same", seed, [1, 0] * 10))
        paths.append(_eval(tmp_path, "ch9", "fails", seed, [0] * 10 + [1] * 10, ["z"] * 9 + ["xy"] + [None] * 10))
    findings = [
        Comparison("a", "ch9", "9.1", "good beats bad", "good", "bad", 0.9, 0.5),
        Comparison("b", "ch9", "9.1", "bad beats good", "bad", "good", 0.9, 0.5),
        Comparison("c", "ch9", "9.1", "same beats same", "same", "same", 0.6, 0.5),
        Comparison("d", "ch9", "9.1", "missing", "good", "absent", 0.6, 0.5),
        MostFailures("e", "ch9", "9.1", "failures in z", ("fails",), "z"),
        Pending("f", "ch10", "10.1", "not built"),
    ]
    rows = write_findings(findings, paths, tmp_path / "findings.json", tmp_path / "findings.md")
    verdicts = {r["id"]: r["verdict"] for r in rows}
    assert verdicts == {"a": "holds", "b": "reversed", "c": "unresolved", "d": "not_run", "e": "holds", "f": "not_run"}
    a = rows[0]
    assert a["effect"] == pytest.approx(0.9 - 0.2) and a["ci_low"] > 0 and a["p_value"] < 1e-6
    assert a["n"] == 60 and a["thesis_effect"] == pytest.approx(0.4) and a["n_needed"] >= 1
    written = json.loads((tmp_path / "findings.json").read_text())["findings"]
    assert all(KEYS <= set(r) for r in written)
    md = (tmp_path / "findings.md").read_text()
    assert "| a |" in md and "**holds**" in md and "McNemar" in md


def test_unpaired_episode_counts_are_an_error(tmp_path):
    paths = [_eval(tmp_path, "ch9", "x", 0, [1, 0]), _eval(tmp_path, "ch9", "y", 0, [1, 0, 1])]
    with pytest.raises(ValueError, match="same episodes"):
        write_findings(
            [Comparison("a", "ch9", "9", "x beats y", "x", "y", 0.6, 0.5)],
            paths,
            tmp_path / "f.json",
            tmp_path / "f.md",
        )
