"""Evaluation in rounds (reap.core.rounds): the plan a config gives, merging a model's rounds,
and the decision after a round."""

import json

import numpy as np
import pytest

from reap.core import rounds
from reap.core.findings import Comparison, MostFailures, Within

ADAPTIVE = {"round_scenes": 10, "max_rounds": 4, "alpha": 0.05}


def test_the_plan_of_a_fixed_and_of_an_adaptive_evaluation():
    fixed = rounds.RoundPlan.from_eval({"trials": 20, "adaptive": None}, "trials")
    assert (fixed.round_scenes, fixed.fixed_rounds, fixed.max_rounds, fixed.adaptive) == (20, 1, 1, False)
    assert not fixed.decided_after(0)
    plan = rounds.RoundPlan.from_eval({"trials": 20, "adaptive": ADAPTIVE}, "trials")
    assert (plan.round_scenes, plan.fixed_rounds, plan.max_rounds, plan.adaptive) == (10, 2, 4, True)
    assert [plan.decided_after(r) for r in range(4)] == [False, True, True, False]
    assert plan.first_scene(3) == 30


def test_a_bad_adaptive_block_is_named_by_key():
    errors = rounds.config_errors("ch6", {"trials": 25, "adaptive": ADAPTIVE}, "trials")
    assert any(e.startswith("ch6.eval.adaptive.round_scenes") for e in errors), errors
    errors = rounds.config_errors("ch6", {"trials": 50, "adaptive": {**ADAPTIVE, "max_rounds": 2}}, "trials")
    assert any(e.startswith("ch6.eval.adaptive.max_rounds") for e in errors), errors
    assert rounds.config_errors("ch6", {"trials": 20, "adaptive": ADAPTIVE}, "trials") == []


def _summarise(record):
    return {"trials": len(record["successes"]), "success_rate": float(np.mean(record["successes"]))}


MERGE = rounds.RoundMerge(per_scene=("successes", "steps"), summarise=_summarise, volatile=("wall_seconds",))


def _round(r, successes, **extra):
    return {"variant": "A", "seed": 0, "eval_seed": 7, "round": r, "first_scene": 2 * r, "round_plan": None,
            "successes": successes, "steps": [10 + r] * len(successes), "wall_seconds": 1.0 + r,
            **_summarise({"successes": successes}), **extra}  # fmt: skip


def test_rounds_merge_into_what_one_evaluation_would_hold():
    merged = MERGE.merge([_round(1, [0, 1]), _round(0, [1, 1])])
    assert merged["successes"] == [1, 1, 0, 1] and merged["steps"] == [10, 10, 11, 11]
    assert merged["trials"] == 4 and merged["success_rate"] == pytest.approx(0.75)
    assert merged["wall_seconds"] == 1.0 and [r["wall_seconds"] for r in merged["rounds"]] == [1.0, 2.0]
    assert "round" not in merged and "first_scene" not in merged


def test_rounds_with_a_gap_or_other_settings_are_refused():
    with pytest.raises(ValueError, match="consecutive"):
        MERGE.merge([_round(0, [1, 1]), _round(2, [0, 1])], source="eval.json")
    with pytest.raises(ValueError, match="'eval_seed'"):
        MERGE.merge([_round(0, [1, 1]), _round(1, [0, 1], eval_seed=8)], source="eval.json")


FINDINGS = [
    Comparison("x", "chX", "1", "A beats B", "A", "B", 0.9, 0.3),
    Comparison("y", "chX", "1", "C beats D", "C", "D", 0.6, 0.5),
    Within("z", "chX", "1", "E costs little against F", "E", "F", 0.2, 0.9, 0.9),
    MostFailures("w", "chX", "1", "failures are z", ("A",), "z"),
]
PLAN = rounds.RoundPlan(round_scenes=10, fixed_rounds=1, max_rounds=3, alpha=0.05, adaptive=True)


def _successes(rate_a, rate_b, scenes, seed=0):
    rng = np.random.default_rng(seed)
    return (
        {s: list((rng.random(scenes) < rate_a).astype(int)) for s in range(3)},
        {s: list((rng.random(scenes) < rate_b).astype(int)) for s in range(3)},
    )


def test_a_decided_finding_releases_its_variants_and_an_open_one_keeps_them():
    a, b = [[1] * 10] * 3, [[0] * 10] * 3  # A always, B never: decided in one round
    c, d = _successes(0.5, 0.5, 10, seed=1)
    successes = {"A": dict(enumerate(a)), "B": dict(enumerate(b)), "C": c, "D": d}
    decision = rounds.decide_round(FINDINGS, successes, PLAN, 0)
    assert decision["findings"]["x"]["verdict"] == "holds" and decision["findings"]["x"]["decided"]
    assert decision["open"] == ["y"] and decision["next_variants"] == ["C", "D"] and decision["next_round"] == 1
    assert "z" not in decision["findings"] and "w" not in decision["findings"]  # E, F not built; no pair
    json.dumps(decision)  # what the checkpoint writes


def test_a_decision_is_not_reopened_and_the_cap_ends_the_rounds():
    successes = {"A": {s: [1] * 10 for s in range(3)}, "B": {s: [0] * 10 for s in range(3)}}
    first = rounds.decide_round(FINDINGS[:1], successes, PLAN, 0)
    # later data that would not decide it on its own leave the earlier decision as it was
    flipped = {"A": {s: [1] * 10 + [0] * 10 for s in range(3)}, "B": {s: [0] * 10 + [1] * 10 for s in range(3)}}
    again = rounds.decide_round(FINDINGS[:1], flipped, PLAN, 1, previous=first)
    assert again["findings"]["x"] == first["findings"]["x"]
    c, d = _successes(0.5, 0.5, 30, seed=2)
    last = rounds.decide_round(FINDINGS[1:2], {"C": c, "D": d}, PLAN, 2)
    assert last["open"] == ["y"] and last["cap_reached"] and last["next_variants"] == [] and last["next_round"] is None


def test_round_records_group_by_variant_and_seed_in_round_order(tmp_path):
    paths = []
    for r, successes in ((1, [0, 0]), (0, [1, 1])):
        path = tmp_path / f"round{r}.json"
        path.write_text(json.dumps(_round(r, successes)))
        paths.append(path)
    records = rounds.read_round_records(paths)
    assert rounds.successes_by_variant(records) == {"A": {0: [1, 1, 0, 0]}}
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    with pytest.raises(ValueError, match="bad.json"):
        rounds.read_round_records([bad])
