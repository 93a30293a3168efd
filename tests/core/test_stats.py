"""Paired tests on shared evaluation episodes."""

import numpy as np
import pytest
from scipy import stats as sps

from reap.core import stats


def test_paired_outcomes_pair_by_seed_and_episode():
    a, b, seeds = stats.paired_outcomes({0: [1, 0, 1], 2: [1, 1, 1], 5: [0, 0, 0]}, {2: [0, 1, 0], 0: [1, 1, 0]})
    assert seeds == [0, 2]
    assert a.tolist() == [[1, 0, 1], [1, 1, 1]] and b.tolist() == [[1, 1, 0], [0, 1, 0]]
    with pytest.raises(ValueError, match="same episodes"):
        stats.paired_outcomes({0: [1, 0]}, {0: [1, 0, 1]})
    with pytest.raises(ValueError, match="no seed"):
        stats.paired_outcomes({0: [1]}, {1: [1]})


def test_mcnemar_counts_only_discordant_pairs():
    a = np.array([1] * 9 + [0] * 2 + [1] * 30 + [0] * 10)
    b = np.array([0] * 9 + [1] * 2 + [1] * 30 + [0] * 10)
    result = stats.mcnemar_exact(a, b)
    assert (result["only_a"], result["only_b"]) == (9, 2)
    assert result["p_value"] == pytest.approx(sps.binomtest(9, 11, 0.5).pvalue)
    assert stats.mcnemar_exact(b, a)["p_value"] == pytest.approx(result["p_value"])
    assert stats.mcnemar_exact(a, a)["p_value"] == 1.0  # concordant pairs carry no evidence


def test_hierarchical_bootstrap_interval():
    ones, zeros = np.ones((3, 20)), np.zeros((3, 20))
    assert stats.hierarchical_bootstrap(ones, zeros) == (1.0, 1.0)
    assert stats.hierarchical_bootstrap(ones, ones) == (0.0, 0.0)
    rng = np.random.default_rng(1)
    a, b = rng.random((3, 50)) < 0.7, rng.random((3, 50)) < 0.4
    low, high = stats.hierarchical_bootstrap(a, b, seed=3)
    assert low < (a.mean() - b.mean()) < high and high - low < 0.5
    assert stats.hierarchical_bootstrap(a, b, seed=3) == (low, high)  # seeded


def test_pairs_needed_follows_connor_and_shrinks_with_the_effect():
    assert stats.mcnemar_pairs_needed(0.2, 0.3) == 57  # (1.96 sqrt(.3) + 0.8416 sqrt(.26))^2 / .04 = 56.4
    assert stats.mcnemar_pairs_needed(0.4, 0.3) < stats.mcnemar_pairs_needed(0.2, 0.3)
    assert stats.mcnemar_pairs_needed(0.2, 0.05) == stats.mcnemar_pairs_needed(0.2, 0.2)  # discordance >= |delta|
    assert stats.mcnemar_pairs_needed(0.0, 0.3) is None


def test_proportion_test_against_one_half():
    result = stats.proportion_test(18, 20)
    assert result["share"] == 0.9 and result["ci_low"] > 0.5 and result["p_value"] < 0.01
