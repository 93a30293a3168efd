"""The confidence sequence by betting (reap.core.sequential): the reference implementation's
wealth, coverage at every n, and the verdicts it gives."""

import numpy as np
import pytest

from reap.core import sequential

# Twenty scenes' differences, mapped to [0, 1] ((d + 1) / 2).
Y = np.array([1, 1, 0.5, 1, 0.5, 0.5, 1, 0, 1, 1, 0.5, 1, 1, 0.5, 1, 1, 0.5, 1, 1, 1], float)

# The wealth after 5, 10 and 20 scenes from confseq 0.0.11's betting_mart (Waudby-Smith's
# reference implementation of the hedged capital process; theta = 1/2 two-sided, 1 and 0 the
# one-sided processes), default bets (lambda_predmix_eb) and truncation (1/2).
REFERENCE = {
    (0.5, sequential.TWO_SIDED): [1.6875, 2.84765625, 48.65487671],
    (0.5, sequential.GREATER): [3.375, 5.6953125, 97.30975342],
    (0.5, sequential.LESS): [0.125, 0.0234375, 0.0001831054688],
    (0.4, sequential.TWO_SIDED): [3.391479492, 10.22411835, 700.375575],
    (0.4, sequential.GREATER): [6.782958984, 20.4482367, 1180.146587],
    (0.4, sequential.LESS): [0.1050347222, 0.01604697145, 9.656448478e-05],
}


@pytest.mark.parametrize(("m", "side"), sorted(REFERENCE))
def test_the_wealth_is_the_reference_implementations(m, side):
    wealth = sequential.capital(Y, m, side=side)
    np.testing.assert_allclose(wealth[[4, 9, 19]], REFERENCE[(m, side)], rtol=1e-8)


def test_the_bets_use_only_the_past():
    bets = sequential.plug_in_bets(Y, 0.05)
    changed = Y.copy()
    changed[10:] = 1 - changed[10:]
    np.testing.assert_allclose(sequential.plug_in_bets(changed, 0.05)[:11], bets[:11], rtol=1e-12)


def test_the_sequence_covers_the_mean_at_every_n_at_once():
    # 1000 sequences of 200 scenes with a known mean: the share whose sequence ever misses
    # the mean stays below alpha (Ville's inequality; the betting sequence is conservative).
    rng = np.random.default_rng(5)
    values = np.array([-1.0, -2 / 3, -1 / 3, 0.0, 1 / 3, 2 / 3, 1.0])
    probs = np.array([0.05, 0.1, 0.15, 0.3, 0.2, 0.12, 0.08])
    mean = float(values @ probs)
    y = sequential.to_unit(rng.choice(values, size=(1000, 200), p=probs), -1, 1)
    m = sequential.to_unit(mean, -1, 1)
    missed = sequential.rejected_by(y, m)[:, -1]
    assert missed.mean() <= sequential.ALPHA


def test_the_bounds_shrink_and_contain_the_sample_mean():
    d = 2 * Y - 1
    low, high = sequential.confidence_sequence(d)
    assert np.all(np.diff(low) >= 0) and np.all(np.diff(high) <= 0)
    assert low[-1] < d.mean() < high[-1] and -1 <= low[0] <= high[0] <= 1


def test_a_clear_difference_holds_and_a_null_one_stays_open():
    assert sequential.sequential_verdict(2 * Y - 1)["verdict"] == "holds"
    assert sequential.sequential_verdict(-(2 * Y - 1))["verdict"] == "reversed"
    balanced = np.tile([1.0, -1.0, 0.0, 1 / 3, -1 / 3], 8)
    reading = sequential.sequential_verdict(balanced, thesis_effect=0.9)
    assert reading["verdict"] == "unresolved" and reading["cs_low"] < 0 < reading["cs_high"]


def test_a_small_difference_on_many_scenes_excludes_the_thesis_effect():
    rng = np.random.default_rng(0)
    d = rng.choice([-1 / 3, 0.0, 1 / 3], size=600, p=[0.3, 0.4, 0.3])
    reading = sequential.sequential_verdict(d, thesis_effect=0.4)
    assert reading["verdict"] == "unresolved" and reading["effect_excluded"]
    assert -0.4 < reading["cs_low"] and reading["cs_high"] < 0.4 and reading["decided_at"] <= 600


def test_non_inferiority_reads_one_sided_bounds_against_the_margin():
    zeros = np.zeros(60)
    reading = sequential.sequential_verdict(zeros, margin=0.3)
    assert reading["sides"] == "one-sided" and reading["cs_low"] > -0.3 and reading["verdict"] == "holds"
    assert sequential.sequential_verdict(-np.ones(60), margin=0.3)["verdict"] == "reversed"


def test_observations_outside_the_range_are_refused():
    with pytest.raises(ValueError, match=r"\[-1.0, 1.0\]"):
        sequential.confidence_sequence(np.array([0.5, 1.5]))
