"""Paired comparisons of two policies evaluated on the same episodes.

Every variant of a chapter is rolled out on the same evaluation episodes (and seeds), so
two variants' outcomes pair up episode by episode.  The tests here use that pairing:

* the exact McNemar test: under "no difference" each discordant pair (one succeeded, the
  other failed) goes either way with probability 1/2, so the count one way is
  Binomial(b + c, 1/2), tested with ``scipy.stats.binomtest``;
* a hierarchical bootstrap of the success-rate difference: seeds are resampled, then
  episodes within each drawn seed (pairs kept together), so the interval carries both the
  seed-to-seed and the episode-to-episode variation;
* the number of pairs McNemar needs to detect a given difference at a given power
  (Connor 1987), from the discordance rate the reproduction measured.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
from scipy import stats

Z_95 = stats.norm.ppf(0.975)


def paired_outcomes(a: Mapping[int, Sequence], b: Mapping[int, Sequence]) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """The per-episode outcomes of two variants on the seeds both have, paired.

    ``a`` and ``b`` map a seed to that seed's per-episode successes.  Returns (a outcomes,
    b outcomes) as (seeds, episodes) 0/1 arrays and the seeds used.  The evaluation
    episodes are shared, so a seed's episode lists must have the same length.
    """
    seeds = sorted(set(a) & set(b))
    if not seeds:
        raise ValueError("no seed evaluated for both variants")
    lengths = {len(a[s]) for s in seeds} | {len(b[s]) for s in seeds}
    if len(lengths) != 1:
        raise ValueError(f"paired outcomes need the same episodes for every seed and variant, got lengths {lengths}")
    as_array = lambda d: np.array([[int(bool(x)) for x in d[s]] for s in seeds], dtype=np.int64)
    return as_array(a), as_array(b), seeds


def mcnemar_exact(a: np.ndarray, b: np.ndarray) -> dict:
    """Exact two-sided McNemar test on paired 0/1 outcomes (pooled over seeds)."""
    a, b = np.asarray(a).ravel(), np.asarray(b).ravel()
    only_a = int(np.sum((a == 1) & (b == 0)))
    only_b = int(np.sum((a == 0) & (b == 1)))
    discordant = only_a + only_b
    p = 1.0 if discordant == 0 else float(stats.binomtest(only_a, discordant, 0.5).pvalue)
    return {"only_a": only_a, "only_b": only_b, "p_value": p}


def hierarchical_bootstrap(
    a: np.ndarray, b: np.ndarray, *, n_boot: int = 4000, seed: int = 0, level: float = 0.95
) -> tuple[float, float]:
    """Percentile interval of mean(a - b): seeds resampled, then episodes within each seed."""
    diff = np.asarray(a, float) - np.asarray(b, float)  # (seeds, episodes)
    n_seeds, n_episodes = diff.shape
    rng = np.random.default_rng(seed)
    seed_idx = rng.integers(0, n_seeds, size=(n_boot, n_seeds))
    episode_idx = rng.integers(0, n_episodes, size=(n_boot, n_seeds, n_episodes))
    means = diff[seed_idx[..., None], episode_idx].mean(axis=(1, 2))
    tail = (1.0 - level) / 2.0
    low, high = np.quantile(means, [tail, 1.0 - tail])
    return float(low), float(high)


def paired_comparison(a: Mapping[int, Sequence], b: Mapping[int, Sequence]) -> dict:
    """Two variants on their shared episodes ({seed: per-episode successes} each): the
    difference in success, its hierarchical bootstrap interval and the exact McNemar test."""
    x, y, seeds = paired_outcomes(a, b)
    test = mcnemar_exact(x, y)
    low, high = hierarchical_bootstrap(x, y)
    return {
        "difference": float(x.mean() - y.mean()),
        "ci_low": low,
        "ci_high": high,
        "only_a": test["only_a"],
        "only_b": test["only_b"],
        "p_value": test["p_value"],
        "seeds": seeds,
    }


def mcnemar_pairs_needed(delta: float, discordance: float, *, alpha: float = 0.05, power: float = 0.8) -> int | None:
    """Pairs McNemar's test needs to detect a difference ``delta`` in success rate (Connor 1987).

    ``discordance`` is the probability that a pair is discordant (b + c over n); it cannot be
    below |delta|, and is raised to it where the measured rate is smaller.  None for delta 0.
    """
    delta = abs(float(delta))
    if delta == 0.0 or math.isnan(delta):
        return None
    psi = max(float(discordance), delta)
    z_a, z_b = stats.norm.ppf(1 - alpha / 2), stats.norm.ppf(power)
    n = (z_a * math.sqrt(psi) + z_b * math.sqrt(max(psi - delta**2, 0.0))) ** 2 / delta**2
    return int(math.ceil(n))


def proportion_test(successes: int, n: int, p0: float = 0.5) -> dict:
    """Exact binomial test of a proportion against ``p0`` (two-sided), with its Clopper-Pearson interval."""
    if n == 0:
        return {"share": math.nan, "ci_low": math.nan, "ci_high": math.nan, "p_value": math.nan}
    result = stats.binomtest(successes, n, p0)
    ci = result.proportion_ci(confidence_level=0.95, method="exact")
    return {"share": successes / n, "ci_low": float(ci.low), "ci_high": float(ci.high), "p_value": float(result.pvalue)}
