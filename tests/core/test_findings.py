"""Findings get a verdict from paired tests on the evaluations."""

import json

import pytest

from reap.core.findings import Comparison, MostFailures, Within, write_findings

KEYS = {
    "id", "claim", "verdict", "effect", "ci_low", "ci_high", "p_value", "n", "n_seeds", "n_scenes",
    "n_needed", "n_needed_text", "test", "interval",
}  # fmt: skip


def _eval(root, chapter, variant, seed, successes, causes=None, **extra):
    path = root / chapter / variant / f"seed{seed}" / "eval.json"
    path.parent.mkdir(parents=True)
    record = {"variant": variant, "seed": seed, "successes": successes, "eval_seed": 5150, **extra}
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
    ]
    rows = write_findings(findings, paths, tmp_path / "findings.json", tmp_path / "findings.md")
    verdicts = {r["id"]: r["verdict"] for r in rows}
    assert verdicts == {"a": "holds", "b": "reversed", "c": "unresolved", "d": "not_run", "e": "holds"}
    a = rows[0]
    assert a["effect"] == pytest.approx(0.9 - 0.2) and a["ci_low"] > 0 and a["p_value"] < 0.01
    assert (a["n"], a["n_seeds"], a["n_scenes"], a["informative_scenes"]) == (60, 3, 20, 18)
    assert a["thesis_effect"] == pytest.approx(0.4) and a["n_needed"] >= 1
    assert "sign-flip" in a["test"] and "pigeonhole" in a["interval"]
    written = json.loads((tmp_path / "findings.json").read_text())["findings"]
    assert all(KEYS <= set(r) for r in written)
    md = (tmp_path / "findings.md").read_text()
    assert "| a |" in md and "**holds**" in md and "sign-flip" in md and "3 × 20" in md


def _one(tmp_path, finding, a_rows, b_rows, a="a", b="b"):
    paths = [_eval(tmp_path, "ch9", a, s, [int(x) for x in r]) for s, r in enumerate(a_rows)]
    paths += [_eval(tmp_path, "ch9", b, s, [int(x) for x in r]) for s, r in enumerate(b_rows)]
    return write_findings([finding], paths, tmp_path / "f.json", tmp_path / "f.md")[0]


BEATS = Comparison("x", "ch9", "9", "a beats b", "a", "b", 0.8, 0.3)
NOT_WORSE = Within("y", "ch9", "9", "a costs at most 10 points", "a", "b", 0.10, 0.6, 0.62)


@pytest.mark.parametrize(
    ("case", "finding", "a_rows", "b_rows"),
    [
        ("all concordant", BEATS, [[1, 0, 1, 1, 0, 1, 1]] * 3, [[1, 0, 1, 1, 0, 1, 1]] * 3),
        ("one pair", BEATS, [[1]], [[0]]),
        ("three seeds x one scene", BEATS, [[1]] * 3, [[0]] * 3),
        ("one seed x five scenes", BEATS, [[1] * 5], [[0] * 5]),
        ("wins concentrated on two shared scenes", BEATS, [[1, 1, 0, 0, 0]] * 3, [[0] * 5] * 3),
        ("all successes, non-inferiority", NOT_WORSE, [[1] * 4] * 3, [[1] * 4] * 3),
        ("all failures, non-inferiority", NOT_WORSE, [[0] * 40] * 3, [[0] * 40] * 3),
    ],
)
def test_findings_do_not_over_claim(tmp_path, case, finding, a_rows, b_rows):
    row = _one(tmp_path, finding, a_rows, b_rows)
    assert row["verdict"] == "unresolved", case
    scenes = len(a_rows[0])
    # what was run did not resolve it: n needed is more than that, or "more than" it where unknown
    assert (row["n_needed"] or 0) > scenes or row["n_needed_text"] == f"more than {scenes}"


def test_a_real_effect_holds(tmp_path):
    rng = __import__("numpy").random.default_rng(4)
    row = _one(tmp_path, BEATS, (rng.random((3, 20)) < 0.9).astype(int), (rng.random((3, 20)) < 0.2).astype(int))
    assert row["verdict"] == "holds" and row["p_value"] < 0.05 and row["ci_low"] > 0


def test_equal_success_supports_non_inferiority(tmp_path):
    rows = [[1] * 50 + [0] * 10] * 3  # 60 scenes: fewer cannot tell 83 % from 73 % at the null boundary
    row = _one(tmp_path, NOT_WORSE, rows, rows)
    assert row["verdict"] == "holds" and row["ci_low"] > -0.10 and row["test"].startswith("one-sided")


def test_findings_refuse_evaluations_on_other_scenes(tmp_path):
    paths = [_eval(tmp_path, "ch9", "a", 0, [1, 0, 1], scene_sha256=["aaa", "aab", "aac"])]
    paths.append(_eval(tmp_path, "ch9", "b", 0, [1, 1, 0], scene_sha256=["aaa", "bbb", "aac"]))
    with pytest.raises(ValueError, match=r"a/seed0/eval.json and .*b/seed0/eval.json were not evaluated on the same"):
        write_findings([BEATS], paths, tmp_path / "f.json", tmp_path / "f.md")
    other_seed = [_eval(tmp_path, "ch9", "c", 0, [1, 0]), _eval(tmp_path, "ch9", "d", 0, [1, 0], eval_seed=1)]
    with pytest.raises(ValueError, match="same scenes"):
        write_findings(
            [Comparison("z", "ch9", "9", "c beats d", "c", "d", 0.6, 0.5)],
            other_seed,
            tmp_path / "g.json",
            tmp_path / "g.md",
        )


def test_evaluations_of_different_lengths_compare_on_the_scenes_both_ran(tmp_path):
    # scenes are a pure function of (evaluation seed, index), so a model evaluated in more
    # rounds (reap.core.rounds) shares the first rounds' scenes with one evaluated in fewer
    paths = [
        _eval(tmp_path, "ch9", "x", 0, [1, 0], scene_sha256=["s0", "s1"]),
        _eval(tmp_path, "ch9", "y", 0, [1, 0, 1], scene_sha256=["s0", "s1", "s2"]),
    ]
    finding = Comparison("a", "ch9", "9", "x beats y", "x", "y", 0.6, 0.5)
    (row,) = write_findings([finding], paths, tmp_path / "f.json", tmp_path / "f.md")
    assert row["n_scenes"] == 2 and row["design"] == "fixed" and row["success"] == {"x": 0.5, "y": 0.5}
    shifted = [paths[0], _eval(tmp_path, "ch9", "z", 0, [1, 0, 1], scene_sha256=["s9", "s1", "s2"])]
    with pytest.raises(ValueError, match="same scenes"):
        write_findings([Comparison("b", "ch9", "9", "x beats z", "x", "z", 0.6, 0.5)], shifted,
                       tmp_path / "g.json", tmp_path / "g.md")  # fmt: skip


def test_a_finding_says_what_data_its_runs_were_trained_on(tmp_path):
    source = {"kind": "generated", "seed": 7000, "demos": 20}
    rows = [[1, 0, 1, 1]] * 2
    paths = [_eval(tmp_path, "ch9", v, s, r, data_source=source) for v in "ab" for s, r in enumerate(rows)]
    row = write_findings([BEATS], paths, tmp_path / "f.json", tmp_path / "f.md")[0]
    assert row["data_source"] == source


def test_failure_shares_refuse_causes_read_against_different_thresholds(tmp_path):
    tolerances = [{"xy_mm": 5.0, "z_above_mm": 4.0, "z_below_mm": 6.0, "source": "envelope.json"}, None]
    paths = [
        _eval(tmp_path, "ch9", "fails", seed, [0, 1, 0], ["z", None, "xy"], cause_tolerances=t)
        for seed, t in enumerate(tolerances)
    ]
    finding = MostFailures("e", "ch9", "9.1", "failures in z", ("fails",), "z")
    with pytest.raises(ValueError, match="different thresholds"):
        write_findings([finding], paths, tmp_path / "f.json", tmp_path / "f.md")


def test_rounds_read_by_the_confidence_sequence(tmp_path):
    # evaluated in rounds with an adaptive plan: the verdict is the sequence's, on the scenes
    # both ran, and the row says which design read it and after how many scenes
    plan = {"round_scenes": 10, "fixed_rounds": 1, "max_rounds": 4, "alpha": 0.05, "adaptive": True}
    paths = []
    for seed in range(3):
        paths.append(_eval(tmp_path, "ch9", "good", seed, [1] * 30, round_plan=plan))
        paths.append(_eval(tmp_path, "ch9", "bad", seed, [0] * 20, round_plan=plan))
    finding = Comparison("s", "ch9", "9", "good beats bad", "good", "bad", 0.9, 0.3)
    (row,) = write_findings([finding], paths, tmp_path / "f.json", tmp_path / "f.md")
    assert row["design"] == "sequential" and row["verdict"] == "holds" and row["n_scenes"] == 20
    assert row["decided_after_scenes"] == 10 and row["rounds"] == 2 and row["ci_low"] > 0
    assert "fixed_design_reading" in row and "sequential, 2 × 10" in (tmp_path / "f.md").read_text()
    mixed = [paths[0], _eval(tmp_path, "ch9", "other", 0, [0] * 20)]
    with pytest.raises(ValueError, match="round plans"):
        write_findings([Comparison("t", "ch9", "9", "g", "good", "other", 0.9, 0.3)], mixed,
                       tmp_path / "g.json", tmp_path / "g.md")  # fmt: skip
