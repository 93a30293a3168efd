"""The evaluation rounds' stopping rule keeps its error rate where peeking at the fixed test
does not (reap.core.stopping): 2,000 simulated null comparisons per setting."""

import numpy as np
import pytest

from reap.core import stats, stopping

ALPHA = 0.05
CAPS = (1, 2, 5, 10)


@pytest.fixture(scope="module")
def null_rows():
    return stopping.null_error_table((0.2, 0.5, 0.8), CAPS, n_sims=2000, design=stopping.Design(max_rounds=max(CAPS)))


def test_the_rounds_rule_keeps_its_type_i_error_at_every_cap(null_rows):
    assert len(null_rows) == 3 * len(CAPS) and all(r["n_sims"] >= 2000 for r in null_rows)
    assert all(r["sequential"] <= ALPHA for r in null_rows), [(r["p"], r["cap"], r["sequential"]) for r in null_rows]


def test_the_fixed_test_read_after_every_round_exceeds_it(null_rows):
    # one look (cap 1) is the fixed design itself; ten looks are optional stopping
    for row in null_rows:
        if row["cap"] == 1:
            assert row["peeking"] == row["fixed"]
    assert all(r["peeking"] > ALPHA for r in null_rows if r["cap"] == max(CAPS)), null_rows


def test_non_inferiority_at_the_margin_holds_at_most_alpha_of_the_time():
    design = stopping.Design(max_rounds=10)
    rng = np.random.default_rng(11)
    scores = stopping.scene_scores(*stopping.simulate_outcomes(0.6, 0.8, design, 2000, rng))
    outcome = stopping.sequential_rule(scores, design, margin=0.2)
    assert outcome.rate(+1) <= ALPHA


def test_a_real_difference_is_found_in_fewer_rounds_than_the_fixed_design_uses():
    design = stopping.Design(max_rounds=10)
    (row,) = stopping.power_table(((0.8, 0.5),), n_sims=500, design=design)
    assert row["sequential_power"] > 0.9 and row["sequential_rounds"] < design.max_rounds / 2


def test_the_exact_sign_flip_p_is_the_projects():
    # Where the scores sum to exactly 0, the project's float mean is a rounding error away from
    # 0 and its p reads 1 - P(T = 0) instead of 1: never near a verdict, so those are left out.
    rng = np.random.default_rng(3)
    for _ in range(25):
        scores = rng.integers(-3, 4, size=int(rng.integers(2, 13)))
        if scores.sum() == 0:
            continue
        assert stopping.sign_flip_p(scores, 3) == pytest.approx(stats.sign_flip_test(scores / 3), abs=1e-12)


def test_the_tables_render_every_row(null_rows):
    power = stopping.power_table(((0.8, 0.5),), n_sims=50)
    text = stopping.markdown(null_rows, power, stopping.Design())
    assert text.count("\n| 0.") == len(null_rows) + 1 and "rounds' rule" in text


def test_readmes_stopping_rule_tables_are_what_the_simulation_gives(null_rows):
    # README's block is `reap stopping-simulation --readme README.md` at its defaults
    from pathlib import Path

    from reap.core.glance import readme_block

    design = stopping.Design(max_rounds=max(CAPS))
    power = stopping.power_table(stopping.STEP_GRID, n_sims=2000, design=design)
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text(encoding="utf-8")
    assert readme_block(readme, stopping.BEGIN, stopping.END) == stopping.readme_block(null_rows, power, design)
