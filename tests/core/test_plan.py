"""``reap plan`` (reap.core.plan): costs read from Snakemake's benchmark files, the rounds an
open finding needs, and what the thesis's own design could detect."""

import json

import numpy as np
import pytest

from reap.core import plan

HEADER = "s\th:m:s\tmax_rss\tmax_vms\tmax_uss\tmax_pss\tio_in\tio_out\tmean_load\tcpu_time\n"


def _bench(root, rule, name, seconds, rss=100.0):
    path = root / rule / f"{name}.tsv"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(HEADER + f"{seconds}\t0:00:{int(seconds)}\t{rss}\t1\t1\t1\t0\t0\t50\t{seconds}\n")


@pytest.fixture
def benchmarks(tmp_path):
    root = tmp_path / "benchmarks"
    _bench(root, "ch9_generate", "shard0", 60)
    _bench(root, "ch9_tune", "a", 120)
    for v in ("a", "b"):
        for s in range(3):
            _bench(root, "ch9_train", f"{v}-seed{s}", 300)
            _bench(root, "ch9_evaluate", f"{v}-seed{s}-round0", 30)
            _bench(root, "ch9_evaluate", f"{v}-seed{s}-round1", 30)
    _bench(root, "ch9_table", "t", 6)
    return root


def test_the_stages_of_a_chapter_from_its_benchmark_files(benchmarks):
    costs = plan.chapter_costs(plan.read_benchmarks(benchmarks))["ch9"]
    assert costs["minutes"] == pytest.approx(
        {"data": 1.0, "tuning": 2.0, "training": 30.0, "evaluation": 6.0, "other": 0.1}
    )
    assert costs["round_minutes"] == pytest.approx(3.0) and costs["model_round_minutes"] == pytest.approx(0.5)
    assert costs["rounds_run"] == 2 and costs["jobs"] == 21 and costs["train_minutes_per_model"] == pytest.approx(5)


def test_a_file_without_seconds_is_named(tmp_path):
    path = tmp_path / "ch9_train" / "x.tsv"
    path.parent.mkdir()
    path.write_text("wall\n3\n")
    with pytest.raises(ValueError, match="x.tsv"):
        plan.read_benchmarks(tmp_path)


def _row(effect_scenes, **extra):
    d = np.asarray(effect_scenes, float)
    return {"id": "9", "chapter": "ch9", "verdict": "unresolved", "effect": float(d.mean()), "scene_differences": list(d),
            "n_scenes": d.size, "n_seeds": 3, "round_scenes": 10, "rounds": d.size // 10, "thesis_effect": 0.3,
            "thesis_success": {"a": 0.8, "b": 0.5}, **extra}  # fmt: skip


def test_an_open_finding_is_priced_in_rounds_and_minutes(benchmarks):
    rng = np.random.default_rng(0)
    row = _row(rng.choice([0.0, 1 / 3, 2 / 3, -1 / 3], size=20, p=[0.4, 0.3, 0.1, 0.2]))
    result = plan.plan(plan.read_benchmarks(benchmarks), [row], cores=2, thesis_trials={"ch9": 50})
    (open_row,) = result["open"]
    assert open_row["forward"]["decided_share"] > 0.5 and open_row["forward"]["median_rounds"] >= 1
    assert open_row["round_minutes"] == pytest.approx(3.0)  # two variants x three seeds x 0.5 min
    assert open_row["wall_minutes_to_decide"] == pytest.approx(open_row["minutes_to_decide"] / 2)
    text = plan.render(result)
    assert "| 9 |" in text and "The thesis's own design" in text


def test_a_null_difference_is_rarely_decided_within_the_horizon():
    forward = plan.expected_rounds(np.tile([1 / 3, -1 / 3, 0.0], 10), round_scenes=10, horizon_rounds=10)
    assert forward["decided_share"] < 0.2


def test_seeds_that_disagree_ask_for_a_seed_not_for_scenes(benchmarks):
    row = _row(np.tile([1 / 3, 0.0], 15), seed_differences={"0": 0.6, "1": -0.4, "2": 0.3})
    spread = plan.seed_versus_scene_spread(row)
    assert spread["seeds_dominate"]
    (open_row,) = plan.plan(plan.read_benchmarks(benchmarks), [row], cores=1, thesis_trials={})["open"]
    assert open_row["one_more_seed_minutes"] == pytest.approx(2 * 5 + 2 * 3 * 0.5)


def test_the_thesis_design_could_not_decide_a_small_effect():
    small = _row(np.tile([1 / 3, -1 / 3, 0.0, 1.0], 10), thesis_effect=0.05)
    large = _row(np.tile([1 / 3, -1 / 3, 0.0, 1.0], 10), thesis_effect=0.6, id="10")
    rows = plan.plan([], [small, large], cores=1, thesis_trials={"ch9": 50})["thesis_design"]
    assert [r["could_decide"] for r in rows] == [False, True]
    json.dumps(rows)
