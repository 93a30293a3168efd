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


def test_sign_flip_test_is_exact_over_scenes():
    assert stats.sign_flip_test(np.ones(5)) == pytest.approx(2 / 2**5)  # every sign the same: the extreme
    assert stats.sign_flip_test(np.ones(6)) == pytest.approx(2 / 2**6)
    assert stats.sign_flip_test(np.array([1.0, 0.0, 0.0])) == 1.0  # one informative scene
    assert stats.sign_flip_test(np.zeros(10)) == 1.0
    d = np.array([1, 1, 1, 1, 1, 1, 1, -1])  # 7 of 8 one way: P(|sum| >= 6) = 2 * 9 / 256
    assert stats.sign_flip_test(d) == pytest.approx(18 / 256)


def test_crossed_bootstrap_resamples_scenes_jointly_across_seeds():
    ones, zeros = np.ones((3, 20)), np.zeros((3, 20))
    assert stats.crossed_bootstrap(ones, zeros) == (1.0, 1.0)
    assert stats.crossed_bootstrap(ones, ones) == (0.0, 0.0)
    # a wins only on scenes 0 and 1, in all three seeds: the seeds add no independent evidence
    a = np.zeros((3, 5))
    a[:, :2] = 1
    low, high = stats.crossed_bootstrap(a, np.zeros((3, 5)))
    assert low == pytest.approx(0.0) and high == pytest.approx(0.8)
    rng = np.random.default_rng(1)
    x, y = rng.random((3, 50)) < 0.7, rng.random((3, 50)) < 0.4
    low, high = stats.crossed_bootstrap(x, y, seed=3)
    assert low < (x.mean() - y.mean()) < high and high - low < 0.5
    assert stats.crossed_bootstrap(x, y, seed=3) == (low, high)  # seeded


def _verdict(a, b, margin=0.0):
    pair = stats.paired_comparison(a, b, margin=margin)
    return stats.paired_verdict(pair, margin=margin), pair


def _seeds(rows):
    return {seed: list(row) for seed, row in enumerate(rows)}


@pytest.mark.parametrize(
    ("case", "a", "b"),
    [
        ("three seeds x one scene, a wins each", _seeds([[1]] * 3), _seeds([[0]] * 3)),
        ("one seed x five scenes, all won by a", _seeds([[1] * 5]), _seeds([[0] * 5])),
        ("a single pair", _seeds([[1]]), _seeds([[0]])),
        ("all concordant", _seeds([[1, 0, 1, 0, 1, 1]] * 3), _seeds([[1, 0, 1, 0, 1, 1]] * 3)),
        ("all failures", _seeds([[0] * 20] * 3), _seeds([[0] * 20] * 3)),
        ("wins on two shared scenes, every seed", _seeds([[1, 1, 0, 0, 0]] * 3), _seeds([[0] * 5] * 3)),
    ],
)
def test_too_little_evidence_is_unresolved(case, a, b):
    verdict, pair = _verdict(a, b)
    assert verdict == "unresolved", case
    assert pair["informative_scenes"] < stats.MIN_INFORMATIVE_SCENES or pair["p_value"] >= stats.ALPHA


def test_a_real_effect_holds_and_its_reverse_is_reversed():
    rng = np.random.default_rng(0)
    good = _seeds((rng.random((3, 20)) < 0.85).astype(int))
    bad = _seeds((rng.random((3, 20)) < 0.25).astype(int))
    verdict, pair = _verdict(good, bad)
    assert verdict == "holds" and pair["ci_low"] > 0 and pair["p_value"] < 0.01
    assert _verdict(bad, good)[0] == "reversed"


def test_non_inferiority_needs_scenes_to_have_been_able_to_fail():
    always = lambda scenes, seeds=3: _seeds([[1] * scenes] * seeds)
    few, _ = _verdict(always(5), always(5), margin=0.1)
    assert few == "unresolved"  # interval [0, 0], but five scenes cannot tell 100 % from 90 %
    one_seed, _ = _verdict(always(6, 1), always(6, 1), margin=0.1)
    assert one_seed == "unresolved"
    many, pair = _verdict(always(30), always(30), margin=0.1)
    assert many == "holds" and pair["p_value"] < 0.05
    rng = np.random.default_rng(2)
    worse = _seeds((rng.random((3, 40)) < 0.4).astype(int))
    reference = _seeds((rng.random((3, 40)) < 0.9).astype(int))
    assert _verdict(worse, reference, margin=0.1)[0] == "reversed"


def test_scenes_needed_follows_the_t_test_power_and_shrinks_with_the_effect():
    d = np.array([1, 0, 0, 1, -1, 1, 0, 1, 0, 0]) / 1.0
    n_small, n_large = stats.scenes_needed(d, 0.2), stats.scenes_needed(d, 0.6)
    assert n_large < n_small
    # the normal approximation ((1.96 + 0.84) * sd / delta)^2 is a lower bound on the t test's n
    assert n_small >= ((1.96 + 0.8416) * d.std(ddof=1) / 0.2) ** 2
    assert stats.scenes_needed(np.zeros(10), 0.3) is None  # no spread measured: cannot be estimated
    assert stats.scenes_needed(d, 0.0) is None
    assert stats.scenes_needed(np.zeros(10), 0.0, margin=0.1, floor_sd=0.3) is not None


def test_clustered_share_counts_a_scene_once():
    # 9 z-failures all on one scene (three seeds x three variants) against 4 x-y failures on four scenes
    share = stats.clustered_share([9, 0, 0, 0, 0], [9, 1, 1, 1, 1])
    assert share["share"] == pytest.approx(9 / 13) and share["p_value"] >= 0.05
    many = stats.clustered_share([3] * 10 + [0] * 2, [3] * 12)
    assert many["ci_low"] > 0.5 and many["p_value"] < 0.05


def test_proportion_test_against_one_half():
    result = stats.proportion_test(18, 20)
    assert result["share"] == 0.9 and result["ci_low"] > 0.5 and result["p_value"] < 0.01
