"""Anytime-valid inference on paired scene differences: confidence sequences by betting.

Evaluation in rounds (``reap.core.rounds``) adds scenes to a comparison until it is decided.
A fixed-n test read after every round and stopped at the first p < 0.05 no longer keeps its
error rate (optional stopping), so the rounds are judged by a **confidence sequence**: a
sequence of intervals C_1, C_2, ... for the mean that covers it at every n at once,
P(for all n: mean in C_n) >= 1 - alpha, and so at any stopping time, however it is chosen.

The one used here is the hedged-capital confidence sequence of Waudby-Smith & Ramdas
("Estimating means of bounded random variables by betting", JRSS-B 86(1), 2024, sec. 4-5),
with their predictable plug-in bets, as in their reference implementation
(``confseq.betting``): for observations y_i in [0, 1] and a candidate mean m,

    K+_n(m) = prod_i (1 + l+_i (y_i - m)),    K-_n(m) = prod_i (1 - l-_i (y_i - m)),

both nonnegative martingales when the mean is m, so by Ville's inequality a wealth that ever
reaches 1/alpha rejects m with probability at most alpha.  The bets are predictable (they use
y_1 .. y_{i-1} only):

    l_i = sqrt(2 log(1 / a) / (s2_{i-1} i log(1 + i))),   s2_i = (1/4 + sum_j (y_j - mu_j)^2) / (i + 1),
    mu_i = (1/2 + sum_j y_j) / (i + 1),

truncated at c / m (for K+) and c / (1 - m) (for K-) with c = 1/2, so every factor stays
positive.  Two-sided: K_n(m) = max(K+_n / 2, K-_n / 2), each side's bets at a = alpha / 2;
one-sided (a bound on one side only): that side's process alone, its bets at a = alpha.
The sequence is {m : K_n(m) < 1/alpha}, intersected over n (the running intersection,
valid because the sequence is valid uniformly over n).

Why this one: it needs only that the scenes are independent draws with outcomes in a known
range (a scene's difference of seed means lies in [-1, 1]), no normal approximation, and
among the bounded-mean sequences compared by Waudby-Smith & Ramdas it is the tightest of
those that stay cheap to compute; STEP (Snyder et al., RSS 2025) and its successor on safe
anytime-valid inference for policy comparison build on the same testing-by-betting idea.
No maintained library on PyPI provides it for this Python (``confseq`` ships only a C++
sdist, ``expectation`` needs Python >= 3.12), so it is written here and tested against
values of the reference implementation (tests/core/test_sequential.py).

What is random: the scenes, drawn independently from the evaluation distribution; the
trained seeds are fixed.  So the sequence covers the mean over scenes of the seeds'
average difference for these seeds, the same conditional question the fixed design's
sign-flip test asks (``reap.core.stats``); the spread from one seed to the next is what
``reap plan`` prices separately.
"""

from __future__ import annotations

import math

import numpy as np

ALPHA = 0.05
TRUNCATION = 0.5  # c: bets at most c/m (c/(1-m)), as the reference implementation's default
_GRID = 4001  # candidate means on [0, 1] for the sequence's bounds (resolution 2.5e-4)

SEQUENCE_NAME = (
    "betting confidence sequence (Waudby-Smith & Ramdas 2024, hedged capital, predictable plug-in bets) "
    "over scenes of each scene's mean over seeds of the paired difference; valid at every round"
)
TWO_SIDED, GREATER, LESS = "two-sided", "greater", "less"


def plug_in_bets(y: np.ndarray, alpha: float) -> np.ndarray:
    """The predictable plug-in bets l_1 .. l_n for observations ``y`` (last axis: time), before
    truncation: l_i depends on y_1 .. y_{i-1} only."""
    y = np.asarray(y, float)
    n = y.shape[-1]
    t = np.arange(1, n + 1, dtype=float)
    mu = (0.5 + np.cumsum(y, axis=-1)) / (t + 1)
    mu = np.minimum(mu, 1.0)
    s2 = (0.25 + np.cumsum((y - mu) ** 2, axis=-1)) / (t + 1)
    s2_before = np.concatenate([np.full(y.shape[:-1] + (1,), 0.25), s2[..., :-1]], axis=-1)
    return np.sqrt(2.0 * math.log(1.0 / alpha) / (t * np.log1p(t) * s2_before))


def _side_capital(y: np.ndarray, m: np.ndarray, bets: np.ndarray, sign: int) -> np.ndarray:
    """cumprod(1 + sign * l_i (y_i - m)) with l_i truncated to keep every factor positive."""
    with np.errstate(divide="ignore"):
        cap = TRUNCATION / (m if sign > 0 else 1.0 - m)
    lam = np.minimum(bets, cap)
    factors = 1.0 + sign * lam * (y - m)
    return np.cumprod(factors, axis=-1)


def capital(y: np.ndarray, m, *, alpha: float = ALPHA, side: str = TWO_SIDED) -> np.ndarray:
    """The wealth K_1 .. K_n against the mean ``m`` (``y`` in [0, 1], last axis time; ``m``
    broadcasts against ``y``'s leading axes).  ``side``: "greater" bets on a mean above m
    (rejects m when the mean is larger), "less" below, "two-sided" hedges both."""
    y = np.asarray(y, float)
    m = np.asarray(m, float)[..., None]
    if side == TWO_SIDED:
        bets = plug_in_bets(y, alpha / 2)
        return np.maximum(0.5 * _side_capital(y, m, bets, +1), 0.5 * _side_capital(y, m, bets, -1))
    if side not in (GREATER, LESS):
        raise ValueError(f"side must be one of {TWO_SIDED!r}, {GREATER!r}, {LESS!r}, got {side!r}")
    bets = plug_in_bets(y, alpha)
    return _side_capital(y, m, bets, +1 if side == GREATER else -1)


def rejected_by(y: np.ndarray, m, *, alpha: float = ALPHA, side: str = TWO_SIDED) -> np.ndarray:
    """For each n, whether the wealth against ``m`` has reached 1/alpha at some time <= n: the
    sequential test of "mean = m" (or <= m, >= m), valid at any stopping time."""
    return np.maximum.accumulate(capital(y, m, alpha=alpha, side=side) >= 1.0 / alpha, axis=-1)


def to_unit(x: np.ndarray, low: float, high: float) -> np.ndarray:
    return (np.asarray(x, float) - low) / (high - low)


def confidence_sequence(
    x: np.ndarray, *, low: float = -1.0, high: float = 1.0, alpha: float = ALPHA, side: str = TWO_SIDED
) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds of the running-intersection confidence sequence, one per n, for
    the mean of ``x`` (values in [low, high]).  One-sided: "greater" gives a lower bound (the
    upper is ``high``), "less" an upper bound."""
    x = np.asarray(x, float).ravel()
    if x.size and (x.min() < low - 1e-12 or x.max() > high + 1e-12):
        raise ValueError(f"observations must lie in [{low}, {high}]")
    y = np.clip(to_unit(x, low, high), 0.0, 1.0)
    grid = np.linspace(0.0, 1.0, _GRID)
    wealth = capital(np.broadcast_to(y, (grid.size, y.size)), grid, alpha=alpha, side=side)
    inside = wealth < 1.0 / alpha  # (grid, n): the candidates not rejected at n
    # Each n's set, as its hull widened by one grid step (conservative between grid points);
    # an n that rejects every candidate (probability <= alpha) keeps the previous bounds.
    step = 1.0 / (_GRID - 1)
    found = inside.any(axis=0)
    lower = np.where(found, grid[inside.argmax(axis=0)] - step, 0.0)
    upper = np.where(found, grid[grid.size - 1 - inside[::-1].argmax(axis=0)] + step, 1.0)
    lower = np.maximum.accumulate(np.clip(lower, 0.0, 1.0))  # the running intersection
    upper = np.minimum.accumulate(np.clip(upper, 0.0, 1.0))
    upper = np.maximum(upper, lower)
    if side == GREATER:
        upper = np.ones_like(upper)
    elif side == LESS:
        lower = np.zeros_like(lower)
    span = high - low
    return low + span * lower, low + span * upper


def _first(mask: np.ndarray) -> int | None:
    """The 1-based n at which a running condition first holds (None: never)."""
    hits = np.flatnonzero(mask)
    return int(hits[0]) + 1 if hits.size else None


def sequential_verdict(
    differences: np.ndarray, *, margin: float = 0.0, thesis_effect: float | None = None, alpha: float = ALPHA
) -> dict:
    """The verdict of the confidence sequence on per-scene differences in [-1, 1], in scene order.

    Comparison (``margin`` 0; the claim: the difference is positive): the two-sided sequence;
    ``holds`` once its lower bound exceeds 0, ``reversed`` once its upper bound is below 0.
    Where it lies inside (-|thesis_effect|, +|thesis_effect|), the thesis's effect is excluded
    (``effect_excluded``): the difference is smaller than the thesis's, whichever its sign.
    Non-inferiority (``margin`` > 0; the claim: the difference exceeds -margin): a one-sided
    lower bound at ``alpha`` for ``holds`` (above -margin) and a one-sided upper bound at
    ``alpha`` for ``reversed`` (a deficit beyond the margin).  ``decided_at``: the number of
    scenes at which the verdict (or the exclusion) was first reached; the bounds never widen.
    """
    d = np.asarray(differences, float).ravel()
    if d.size == 0:
        return {"verdict": "unresolved", "cs_low": -1.0, "cs_high": 1.0, "decided_at": None, "scenes": 0,
                "effect_excluded": False, "sides": "none"}  # fmt: skip
    if margin:
        low, _ = confidence_sequence(d, alpha=alpha, side=GREATER)
        _, high = confidence_sequence(d, alpha=alpha, side=LESS)
        bound, sides = -float(margin), "one-sided"
    else:
        low, high = confidence_sequence(d, alpha=alpha, side=TWO_SIDED)
        bound, sides = 0.0, "two-sided"
    holds_at, reversed_at = _first(low > bound), _first(high < bound)
    excluded_at = None
    if not margin and thesis_effect:
        delta = abs(float(thesis_effect))
        excluded_at = _first((low > -delta) & (high < delta))
    verdict, decided_at = "unresolved", excluded_at
    if holds_at is not None:
        verdict, decided_at = "holds", holds_at
    elif reversed_at is not None:
        verdict, decided_at = "reversed", reversed_at
    return {
        "verdict": verdict,
        "cs_low": float(low[-1]),
        "cs_high": float(high[-1]),
        "decided_at": decided_at,
        "scenes": int(d.size),
        "effect_excluded": excluded_at is not None,
        "sides": sides,
    }
