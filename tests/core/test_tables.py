"""The tables' kit: cells grouped by seed, success over seeds, the thesis beside it, Markdown cells."""

from __future__ import annotations

import math

import numpy as np
import pytest

from reap.core import tables
from reap.core.stats import wilson_interval
from reap.core.tables import markdown as md


def _record(seed: int, successes: list[int], **fields) -> dict:
    return {"seed": seed, "successes": successes, "_path": f"runs/seed{seed}/eval.json", **fields}


def test_success_over_seeds_is_the_mean_of_the_seeds_rates_and_the_pooled_interval():
    recs = [_record(0, [1, 1, 0, 1]), _record(1, [1, 0]), _record(2, [0, 0, 0, 1])]
    success = tables.success_over_seeds(recs)
    rates = [0.75, 0.5, 0.25]
    assert success.mean == pytest.approx(np.mean(rates)) and success.std == pytest.approx(np.std(rates, ddof=1))
    assert (success.ci_low, success.ci_high) == wilson_interval(5, 10)  # all ten trials pooled
    assert (success.seeds_text(), success.total, success.trials_span(), success.trials_listed()) == (
        "0;1;2",
        10,
        "2-4",
        "2;4",
    )
    assert list(success.columns()) == list(tables.SUCCESS_COLUMNS)
    percent = tables.success_over_seeds(recs, scale=100.0)
    assert percent.mean == pytest.approx(50.0) and percent.ci_high == pytest.approx(100 * success.ci_high)
    assert list(percent.columns("_pct")) == tables.success_columns("_pct")
    one = tables.success_over_seeds([_record(4, [1, 0])])
    assert math.isnan(one.std) and one.trials_span() == "2"


def test_a_cell_takes_one_record_per_seed_and_keeps_their_order():
    recs = [_record(1, [1], task="lift", pipeline="DP"), _record(0, [0], task="lift", pipeline="DP")]
    groups = tables.group_by_seed(recs, ("task", "pipeline"))
    assert list(groups) == [("lift", "DP")] and list(groups[("lift", "DP")]) == [1, 0]
    with pytest.raises(ValueError, match=r"runs/seed1/eval.json: a second eval.json for lift DP seed 1"):
        tables.group_by_seed([*recs, recs[0]], ("task", "pipeline"))
    with pytest.raises(ValueError, match="make_table: no eval.json files given"):
        tables.require_evals([], "make_table")


def test_the_thesis_beside_the_reproduction_and_two_cells_paired():
    assert tables.versus_thesis(0.5, 0.75) == pytest.approx(-0.25)
    assert tables.versus_thesis(0.5, None) is None and tables.versus_thesis(math.nan, 0.5) is None
    a = [_record(0, [1, 1, 0, 1]), _record(1, [1, 1, 0, 1])]
    b = [_record(0, [1, 0, 0, 1]), _record(1, [1, 0, 0, 1])]
    pair = tables.paired_cells(a, b)
    assert pair["difference"] == pytest.approx(0.25) and (pair["only_a"], pair["only_b"]) == (2, 0)


def test_markdown_cells_write_a_dash_for_what_is_missing():
    assert md.plus_minus(0.625, 0.1768, 2) == "0.62 ± 0.18" and md.plus_minus(0.5, math.nan, 2) == "0.50"
    assert md.interval(0.25, 0.75, 1) == "0.2–0.8"
    assert (md.number(None, 2), md.signed(None, 1), md.count(None), md.percent(math.nan)) == (md.DASH,) * 4
    assert (md.signed(-3.04, 1), md.count(1234567.0)) == ("-3.0", "1,234,567")
    assert (md.percent(0.975, 1), md.percent(0.55, 1), md.percent(0.554)) == ("97.5%", "55%", "55%")
    assert md.success_percent(0.8, 0.05, 0.61, 0.92) == "80 ± 5% (61%–92%)"
    assert md.success_percent(0.25, math.nan, 0.1, 0.5, decimals=1, note="; wrong 10%") == "25% (10%–50%; wrong 10%)"
    assert md.pair_row("Lift", "A − B", 0.12, -0.03, 0.2, 3, 1, 0.0625) == (
        "| Lift | A − B | +12 pp (-3 to +20) | 3 / 1 | 0.0625 |"
    )
    rows = [{"n_seeds": 3, "trials": "10;8"}, {"n_seeds": 1, "trials": "10"}]
    assert md.seeds_and_trials(rows, "trials") == ("1/3", "10/8")
    assert md.paragraphs(["a", "b"]) == ["a", "", "b", ""]
