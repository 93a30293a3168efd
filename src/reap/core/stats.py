"""Paired comparisons of two policies evaluated on the same scenes, for the whole project.

The design every chapter shares: each variant is trained with seeds s = 1..S and every seed
is rolled out on the same evaluation scenes e = 1..E (the same seeded initial states).  So an
outcome is indexed by (seed, scene), and seeds and scenes are *crossed* random factors: the
outcomes of a scene are correlated across seeds (an easy scene is easy for every seed) and
those of a seed across scenes (a lucky training run).  Treating the S x E pairs as
independent overstates the evidence: 3 seeds that all win on the same 2 scenes are not 6
independent wins.  The procedures here respect that design:

* **the test** is a paired sign-flip (randomisation) test over scenes: the scene is the
  unit, its statistic the mean over seeds of success(a) - success(b), and under "no
  difference" the two variants' labels are exchangeable within a scene, so every scene's
  difference may flip its sign (``scipy.stats.permutation_test`` with
  ``permutation_type="samples"``; exact up to 14 informative scenes, Monte Carlo beyond).
  Its smallest two-sided p is 2 / 2**k for k scenes where the variants differ, so fewer than
  six such scenes cannot reach p < 0.05 whatever the seeds say;
* **the interval** is the pigeonhole (two-way crossed) bootstrap of Owen (2007, "The
  pigeonhole bootstrap", Ann. Appl. Stat. 1(2)): seeds and scenes are resampled
  independently with replacement and the difference averaged over the drawn seed x scene
  grid, so the interval carries both the seed-to-seed and the scene-to-scene variation
  without treating seeds' shared scenes as new draws;
* **non-inferiority** (a costs at most ``margin`` against b; H0: difference <= -margin) is the
  one-sided paired t test on the per-scene differences shifted by the margin, with their
  spread never below what it would be at the null boundary (``null_boundary_sd``): a sign
  flip is not valid there (binary outcomes at the boundary are not symmetric), and a zero
  spread (two variants that always succeed) must not pass at any number of scenes;
* **the scenes needed** for the test to detect a difference at 80 % power come from the
  noncentral t distribution of the paired t test on the per-scene differences (the
  sign-flip test's large-sample equivalent), with the per-scene spread measured here.

McNemar's counts (pairs where only one variant succeeded) are still reported: they say how
much the variants disagreed, but the verdict does not pool them as independent.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

# scipy.stats is imported inside the functions that use it: it takes about two seconds, and
# every `snakemake` invocation imports this module (the findings' definitions, at parse
# time) without computing any statistic.

ALPHA = 0.05
# Below this many scenes where the variants differ, no two-sided sign-flip test can reach
# p < 0.05 (2 / 2**5 = 0.0625): a verdict needs at least six informative scenes.
MIN_INFORMATIVE_SCENES = 6
_EXACT_UP_TO = 2**14  # randomisations: exact enumeration up to 14 informative scenes
_N_BOOT = 4000

TEST_NAME = (
    "paired sign-flip test over scenes (scipy.stats.permutation_test, permutation_type='samples', "
    "on each scene's mean over seeds of the paired difference)"
)
INTERVAL_NAME = "pigeonhole bootstrap: seeds and scenes resampled as crossed factors (Owen 2007), percentile 95%"


def paired_outcomes(a: Mapping[int, Sequence], b: Mapping[int, Sequence]) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """The per-scene outcomes of two variants on the seeds both have, paired.

    ``a`` and ``b`` map a seed to that seed's per-scene successes.  Returns (a outcomes,
    b outcomes) as (seeds, scenes) 0/1 arrays and the seeds used.  The evaluation scenes
    are shared, so every seed's list must have the same length.
    """
    seeds = sorted(set(a) & set(b))
    if not seeds:
        raise ValueError("no seed evaluated for both variants")
    lengths = {len(a[s]) for s in seeds} | {len(b[s]) for s in seeds}
    if len(lengths) != 1:
        raise ValueError(f"paired outcomes need the same episodes for every seed and variant, got lengths {lengths}")
    as_array = lambda d: np.array([[int(bool(x)) for x in d[s]] for s in seeds], dtype=np.int64)
    return as_array(a), as_array(b), seeds


def scene_differences(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Each scene's mean over seeds of success(a) - success(b): the unit the test flips."""
    return (np.asarray(a, float) - np.asarray(b, float)).reshape(np.shape(a)[0], -1).mean(axis=0)


def sign_flip_test(differences: np.ndarray, *, alternative: str = "two-sided", seed: int = 0) -> float:
    """p of the sign-flip test of mean(differences) against 0 (``alternative`` as scipy's).

    Scenes whose difference is exactly 0 carry no evidence and cannot change sign; with
    fewer than two left the p is 1 (one scene's two signs are equally extreme).
    """
    from scipy import stats

    values = np.asarray(differences, float)
    values = values[values != 0.0]
    if values.size < 2:
        return 1.0
    result = stats.permutation_test(
        (values, np.zeros_like(values)),
        lambda x, y, axis: np.mean(x - y, axis=axis),
        permutation_type="samples",
        vectorized=True,
        n_resamples=_EXACT_UP_TO,
        alternative=alternative,
        rng=np.random.default_rng(seed),
    )
    return float(min(1.0, result.pvalue))


def crossed_bootstrap(
    a: np.ndarray, b: np.ndarray, *, n_boot: int = _N_BOOT, seed: int = 0, level: float = 0.95
) -> tuple[float, float]:
    """Percentile interval of mean(a - b) with seeds and scenes resampled independently (Owen 2007)."""
    diff = np.asarray(a, float) - np.asarray(b, float)  # (seeds, scenes)
    n_seeds, n_scenes = diff.shape
    rng = np.random.default_rng(seed)
    seed_idx = rng.integers(0, n_seeds, size=(n_boot, n_seeds))
    scene_idx = rng.integers(0, n_scenes, size=(n_boot, n_scenes))
    means = diff[seed_idx[:, :, None], scene_idx[:, None, :]].mean(axis=(1, 2))
    tail = (1.0 - level) / 2.0
    low, high = np.quantile(means, [tail, 1.0 - tail])
    return float(low), float(high)


def mcnemar_counts(a: np.ndarray, b: np.ndarray) -> tuple[int, int]:
    """(pairs where only a succeeded, pairs where only b did), over every (seed, scene)."""
    a, b = np.asarray(a).ravel(), np.asarray(b).ravel()
    return int(np.sum((a == 1) & (b == 0))), int(np.sum((a == 0) & (b == 1)))


def mcnemar_exact(a: np.ndarray, b: np.ndarray) -> dict:
    """Exact two-sided McNemar test on paired 0/1 outcomes taken as independent pairs.

    Right only where every pair is its own scene (one seed, or unshared scenes); for the
    crossed design use ``paired_comparison``.
    """
    from scipy import stats

    only_a, only_b = mcnemar_counts(a, b)
    discordant = only_a + only_b
    p = 1.0 if discordant == 0 else float(stats.binomtest(only_a, discordant, 0.5).pvalue)
    return {"only_a": only_a, "only_b": only_b, "p_value": p}


def scenes_needed(
    differences: np.ndarray,
    effect: float,
    *,
    margin: float = 0.0,
    floor_sd: float = 0.0,
    alpha: float = ALPHA,
    power: float = 0.8,
) -> int | None:
    """Scenes (each rolled out by every seed) at which the paired test detects ``effect``.

    ``differences`` are the measured per-scene differences; their spread over scenes (at
    least ``floor_sd``) is the noise.  For non-inferiority (``margin`` > 0) the one-sided test
    of effect > -margin.  None where it cannot be estimated: no spread (every scene
    concordant), or the effect is 0 (for non-inferiority: at or below -margin).
    """
    from scipy import stats

    d = np.asarray(differences, float)
    sd = max(float(np.std(d, ddof=1)) if d.size > 1 else 0.0, float(floor_sd))
    target = abs(float(effect)) if not margin else float(effect) + float(margin)
    if not (sd > 0.0) or not (target > 0.0):
        return None
    standardised, sided = target / sd, (1 if margin else 2)

    def achieved(n: int) -> float:  # power of the paired t test with n scenes
        df, nc = n - 1, standardised * math.sqrt(n)
        crit = stats.t.ppf(1 - alpha / sided, df)
        return float(stats.nct.sf(crit, df, nc) + (stats.nct.cdf(-crit, df, nc) if sided == 2 else 0.0))

    high = 2
    while achieved(high) < power:
        high *= 2
        if high > 1 << 20:
            return None
    low = high // 2
    if low < 2 or achieved(low) >= power:
        return high if low < 2 else low
    while high - low > 1:  # the smallest n with the power: achieved(low) < power <= achieved(high)
        mid = (low + high) // 2
        low, high = (low, mid) if achieved(mid) >= power else (mid, high)
    return high


def null_boundary_sd(reference_rate: float, margin: float, n_seeds: int) -> float:
    """The spread of a scene's seed-mean difference if the variant sat exactly at the margin
    (success reference_rate - margin) and the seeds' outcomes were independent Bernoulli draws.

    Non-inferiority is tested against that boundary, as the score tests for paired
    proportions (Nam 1997; Tango 1998) evaluate the variance under the null: two variants
    that both always succeed then need enough scenes before "costs at most the margin" can be
    told from "costs the margin", instead of passing at any n on a zero spread.
    """
    p_ref = min(max(float(reference_rate), 0.0), 1.0)
    p_var = min(max(p_ref - float(margin), 0.0), 1.0)
    return math.sqrt((p_var * (1 - p_var) + p_ref * (1 - p_ref)) / max(int(n_seeds), 1))


def non_inferiority_test(differences: np.ndarray, margin: float, floor_sd: float) -> tuple[float, float]:
    """One-sided p of H0 "mean difference <= -margin" and of H0 ">= -margin" (a deficit beyond it),
    from the paired t test on the per-scene differences with the spread at least ``floor_sd``."""
    from scipy import stats

    d = np.asarray(differences, float)
    n = d.size
    sd = max(float(np.std(d, ddof=1)) if n > 1 else 0.0, float(floor_sd))
    if n < 2 or not sd > 0.0:
        return 1.0, 1.0
    t = (float(d.mean()) + float(margin)) / (sd / math.sqrt(n))
    return float(stats.t.sf(t, n - 1)), float(stats.t.cdf(t, n - 1))


def paired_verdict(comparison: Mapping, *, margin: float = 0.0) -> str:
    """``holds`` / ``reversed`` for a ``paired_comparison`` only when the interval lies beyond 0
    (beyond -margin for non-inferiority) on that side, the test agrees at ALPHA, and at least
    MIN_INFORMATIVE_SCENES scenes carry evidence; ``unresolved`` otherwise."""
    if comparison["informative_scenes"] < MIN_INFORMATIVE_SCENES:
        return "unresolved"
    bound = -float(margin)
    if comparison["ci_low"] > bound and comparison["p_value"] < ALPHA:
        return "holds"
    if comparison["ci_high"] < bound and comparison["p_reversed"] < ALPHA:
        return "reversed"
    return "unresolved"


def paired_comparison(
    a: Mapping[int, Sequence], b: Mapping[int, Sequence], *, margin: float = 0.0, seed: int = 0
) -> dict:
    """Two variants on their shared scenes ({seed: per-scene successes} each).

    Returns the difference in success, its crossed-bootstrap interval, the test's p (the
    two-sided sign-flip test; for ``margin`` > 0 the one-sided non-inferiority test, with the
    one-sided p of a deficit beyond the margin in ``p_reversed``), the McNemar counts, the
    seeds, the scenes, the informative scenes (where the variants differ; every scene for
    non-inferiority) and the per-scene differences.
    """
    x, y, seeds = paired_outcomes(a, b)
    d = scene_differences(x, y)
    low, high = crossed_bootstrap(x, y, seed=seed)
    only_a, only_b = mcnemar_counts(x, y)
    floor_sd = null_boundary_sd(float(y.mean()), margin, len(seeds)) if margin else 0.0
    if margin:
        p, p_reversed = non_inferiority_test(d, margin, floor_sd)
        informative = int(d.size)
    else:
        p = p_reversed = sign_flip_test(d, seed=seed)
        informative = int(np.sum(d != 0.0))
    return {
        "difference": float(x.mean() - y.mean()),
        "ci_low": low,
        "ci_high": high,
        "only_a": only_a,
        "only_b": only_b,
        "p_value": p,
        "p_reversed": p_reversed,
        "seeds": seeds,
        "scenes": int(x.shape[1]),
        "informative_scenes": informative,
        "scene_differences": d,
        "floor_sd": floor_sd,
    }


def clustered_share(of_kind: Sequence[int], total: Sequence[int], *, seed: int = 0, n_boot: int = _N_BOOT) -> dict:
    """Whether most of the events (failures) pooled over scenes are of one kind, scenes as clusters.

    ``of_kind[e]`` and ``total[e]`` count scene e's events over every seed (and variant) that
    met it.  The share is sum(of_kind) / sum(total); its interval is the percentile bootstrap
    over scenes (a scene's events stay together, as they share its start); the test is the
    sign-flip test over scenes of (of_kind - other kinds), whose sign is exchangeable under
    "half of the events are of the kind"; informative scenes are those where the two counts
    differ.
    """
    k, n = np.asarray(of_kind, float), np.asarray(total, float)
    keep = n > 0
    k, n = k[keep], n[keep]
    if n.sum() == 0:
        return {
            "share": math.nan,
            "ci_low": math.nan,
            "ci_high": math.nan,
            "p_value": math.nan,
            "informative_scenes": 0,
        }
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, k.size, size=(n_boot, k.size))
    shares = k[idx].sum(axis=1) / n[idx].sum(axis=1)
    low, high = np.quantile(shares, [0.025, 0.975])
    balance = k - (n - k)
    return {
        "share": float(k.sum() / n.sum()),
        "ci_low": float(low),
        "ci_high": float(high),
        "p_value": sign_flip_test(balance, seed=seed),
        "informative_scenes": int(np.sum(balance != 0)),
        "scenes": int(k.size),
    }


def wilson_interval(successes: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion, as fractions in [0, 1] (the tables' pooled interval)."""
    from scipy import stats

    if n <= 0:
        return (math.nan, math.nan)
    z = float(stats.norm.ppf(0.5 + level / 2))
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def proportion_test(successes: int, n: int, p0: float = 0.5) -> dict:
    """Exact binomial test of a proportion against ``p0`` (two-sided), with its Clopper-Pearson interval."""
    from scipy import stats

    if n == 0:
        return {"share": math.nan, "ci_low": math.nan, "ci_high": math.nan, "p_value": math.nan}
    result = stats.binomtest(successes, n, p0)
    ci = result.proportion_ci(confidence_level=0.95, method="exact")
    return {"share": successes / n, "ci_low": float(ci.low), "ci_high": float(ci.high), "p_value": float(result.pvalue)}
