"""What the evaluation rounds' stopping rule costs and guarantees, by simulation.

Two policies, each trained with ``seeds`` seeds, are rolled out on shared scenes in rounds of
``round_scenes``; after every round the rule of ``reap.core.rounds`` (the ``decide`` target)
stops a comparison once it is decided, or at ``max_rounds``.  Simulated here, for success
rates (p_a, p_b):

* **the sequential rule**: the betting test of ``reap.core.sequential`` read after every
  round (``holds``: the wealth against "no difference" on the positive side reached 1/alpha);
* **the fixed design read after every round** (peeking): the project's fixed-n test, the
  paired sign-flip test over scenes with at least six informative scenes, applied after each
  round and stopped at the first p < alpha: the optional stopping the rounds must not allow;
* **the fixed design**: the same test once, at the cap's scenes.

Outcomes are drawn with a Gaussian copula so that a scene is easier or harder for every
seed and both policies alike (``scene_correlation``; the marginal success rate stays p),
as in the project's crossed design.  The sign-flip test is computed exactly here (a scene's
difference is a multiple of 1/seeds, so the null distribution is a convolution of
binomials); it equals ``reap.core.stats.sign_flip_test`` wherever that one is exact.
The simulation leaves out the fixed design's bootstrap interval, which the project's
verdict also requires: the fixed rule here is the looser of the two, so its error rates are
upper bounds of the project's.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from scipy import stats as scipy_stats

from reap.core import sequential
from reap.core.stats import MIN_INFORMATIVE_SCENES

# Success-rate pairs (p_a, p_b) of the power table: like STEP's grid (Snyder et al. 2025), rates
# from 0.05 to 0.95, differences of 0.1 to 0.3.
STEP_GRID = tuple(
    (round(p + delta, 2), p) for p in (0.05, 0.25, 0.45, 0.65) for delta in (0.1, 0.2, 0.3) if p + delta <= 0.95
) + ((0.95, 0.85), (0.95, 0.75))


@dataclass(frozen=True)
class Design:
    seeds: int = 3
    round_scenes: int = 10
    max_rounds: int = 10
    alpha: float = sequential.ALPHA
    scene_correlation: float = 0.5

    @property
    def max_scenes(self) -> int:
        return self.round_scenes * self.max_rounds


def simulate_outcomes(p_a: float, p_b: float, design: Design, n_sims: int, rng: np.random.Generator):
    """0/1 outcomes of both policies, each (n_sims, seeds, max_scenes)."""
    shape = (n_sims, design.seeds, design.max_scenes)
    rho = float(design.scene_correlation)
    scene = rng.standard_normal((n_sims, 1, design.max_scenes))
    draw = lambda p: (
        scipy_stats.norm.cdf(np.sqrt(rho) * scene + np.sqrt(1 - rho) * rng.standard_normal(shape)) < p
    ).astype(np.int8)  # noqa: E731
    return draw(p_a), draw(p_b)


def scene_scores(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Each scene's sum over seeds of success(a) - success(b): integers in [-seeds, seeds]."""
    return (a.astype(np.int64) - b.astype(np.int64)).sum(axis=1)


@functools.cache
def _null_distribution(counts: tuple[int, ...]) -> tuple[np.ndarray, int]:
    """pmf of sum_i eps_i k_i (eps_i = +-1 fair) for counts[j - 1] scenes of magnitude j, and
    the offset of value 0 in the array."""
    pmf = np.array([1.0])
    offset = 0
    for magnitude, n in enumerate(counts, start=1):
        if not n:
            continue
        binom = scipy_stats.binom.pmf(np.arange(n + 1), n, 0.5)  # value magnitude * (2k - n)
        spread = np.zeros(2 * magnitude * n + 1)
        spread[:: 2 * magnitude] = binom
        pmf = np.convolve(pmf, spread)
        offset += magnitude * n
    return pmf, offset


def sign_flip_p(scores: np.ndarray, seeds: int) -> float:
    """Exact two-sided p of the sign-flip test of mean(scores) = 0 (integer scores)."""
    scores = np.asarray(scores, np.int64)
    scores = scores[scores != 0]
    if scores.size < 2:
        return 1.0
    counts = tuple(int(np.sum(np.abs(scores) == j)) for j in range(1, seeds + 1))
    pmf, offset = _null_distribution(counts)
    observed = abs(int(scores.sum()))
    values = np.arange(pmf.size) - offset
    return float(min(1.0, pmf[np.abs(values) >= observed].sum()))


def _fixed_decision(scores: np.ndarray, design: Design) -> int:
    """+1 holds, -1 reversed, 0 unresolved, by the fixed-n rule on these scenes."""
    informative = int(np.sum(scores != 0))
    if informative < MIN_INFORMATIVE_SCENES or sign_flip_p(scores, design.seeds) >= design.alpha:
        return 0
    return int(np.sign(scores.sum()))


@dataclass(frozen=True)
class Outcome:
    """Per simulated comparison: the verdict (+1 holds, -1 reversed, 0 unresolved) and the
    rounds it used."""

    decision: np.ndarray
    rounds: np.ndarray

    def rate(self, sign: int) -> float:
        return float(np.mean(self.decision == sign))

    def error(self) -> float:
        """Any verdict at all (holds or reversed): the type-I error under "no difference"."""
        return float(np.mean(self.decision != 0))

    def mean_rounds(self) -> float:
        return float(np.mean(self.rounds))


def sequential_rule(scores: np.ndarray, design: Design, margin: float = 0.0) -> Outcome:
    """The rounds' rule: after each round, the betting test of the claim (two-sided for a
    comparison, one-sided against -margin for non-inferiority); stop when it decides."""
    d = np.asarray(scores, float) / design.seeds  # scene differences in [-1, 1]
    y = sequential.to_unit(d, -1.0, 1.0)
    null = float(sequential.to_unit(-float(margin), -1.0, 1.0))
    checks = np.arange(1, design.max_rounds + 1) * design.round_scenes - 1
    if margin:
        up = sequential.rejected_by(y, null, alpha=design.alpha, side=sequential.GREATER)[:, checks]
        down = sequential.rejected_by(y, null, alpha=design.alpha, side=sequential.LESS)[:, checks]
    else:
        bets = sequential.plug_in_bets(y, design.alpha / 2)
        threshold = 1.0 / design.alpha
        m = np.full(y.shape[:-1] + (1,), null)
        up = np.maximum.accumulate(0.5 * sequential._side_capital(y, m, bets, +1) >= threshold, axis=-1)[:, checks]
        down = np.maximum.accumulate(0.5 * sequential._side_capital(y, m, bets, -1) >= threshold, axis=-1)[:, checks]
    decided = up | down
    first = np.where(decided.any(axis=1), decided.argmax(axis=1), design.max_rounds - 1)
    rows = np.arange(len(first))
    decision = np.where(up[rows, first], 1, np.where(down[rows, first], -1, 0))
    return Outcome(decision=decision, rounds=first + 1)


def peeking_rule(scores: np.ndarray, design: Design) -> Outcome:
    """The fixed-n test applied after every round, stopping at its first verdict."""
    decision = np.zeros(len(scores), int)
    rounds = np.full(len(scores), design.max_rounds)
    for i, row in enumerate(scores):
        for r in range(1, design.max_rounds + 1):
            verdict = _fixed_decision(row[: r * design.round_scenes], design)
            if verdict:
                decision[i], rounds[i] = verdict, r
                break
    return Outcome(decision=decision, rounds=rounds)


def fixed_rule(scores: np.ndarray, design: Design) -> Outcome:
    """The fixed-n test once, on every scene up to the cap."""
    decision = np.array([_fixed_decision(row, design) for row in scores], int)
    return Outcome(decision=decision, rounds=np.full(len(scores), design.max_rounds))


def null_error_table(
    rates: tuple[float, ...], caps: tuple[int, ...], *, n_sims: int = 2000, seed: int = 0, design: Design = Design()
) -> list[dict]:
    """Type-I error (any verdict, p_a = p_b) of the sequential rule and of peeking, per rate and cap."""
    rows = []
    for p in rates:
        rng = np.random.default_rng([seed, int(round(p * 1000))])
        a, b = simulate_outcomes(p, p, Design(**{**design.__dict__, "max_rounds": max(caps)}), n_sims, rng)
        scores = scene_scores(a, b)
        for cap in caps:
            capped = Design(**{**design.__dict__, "max_rounds": cap})
            part = scores[:, : capped.max_scenes]
            rows.append({
                "p": p, "cap": cap, "n_sims": n_sims,
                "sequential": sequential_rule(part, capped).error(),
                "peeking": peeking_rule(part, capped).error(),
                "fixed": fixed_rule(part, capped).error(),
            })  # fmt: skip
    return rows


def power_table(
    pairs: tuple[tuple[float, float], ...], *, n_sims: int = 2000, seed: int = 0, design: Design = Design()
) -> list[dict]:
    """For each (p_a, p_b): how often each rule finds "a better" by the cap, and the rounds used."""
    rows = []
    for p_a, p_b in pairs:
        rng = np.random.default_rng([seed, int(round(p_a * 1000)), int(round(p_b * 1000))])
        scores = scene_scores(*simulate_outcomes(p_a, p_b, design, n_sims, rng))
        seq, fixed = sequential_rule(scores, design), fixed_rule(scores, design)
        rows.append({
            "p_a": p_a, "p_b": p_b, "n_sims": n_sims,
            "sequential_power": seq.rate(+1), "sequential_rounds": seq.mean_rounds(),
            "fixed_power": fixed.rate(+1), "fixed_rounds": float(design.max_rounds),
        })  # fmt: skip
    return rows


BEGIN = "<!-- stopping-rule: generated by `reap stopping-simulation`; do not edit -->"
END = "<!-- end of stopping-rule -->"


def readme_block(null_rows: list[dict], power_rows: list[dict], design: Design) -> str:
    """The tables as README's generated block, markers included."""
    return f"{BEGIN}\n{markdown(null_rows, power_rows, design)}{END}\n"


def markdown(null_rows: list[dict], power_rows: list[dict], design: Design) -> str:
    """Both tables as the Markdown that docs and README include."""
    lines = [
        (
            f"Simulated: {design.seeds} seeds, rounds of {design.round_scenes} scenes, alpha {design.alpha:g}, "
            f"scene correlation {design.scene_correlation:g} (`reap stopping-simulation`)."
        ),
        "",
        "Type-I error (a verdict where the policies are equal), per success rate and cap (rounds):",
        "",
        "| p | cap | simulations | rounds' rule | fixed test after every round | fixed test at the cap |",
        "|---:|---:|---:|---:|---:|---:|",
    ]
    for r in null_rows:
        lines.append(
            f"| {r['p']:.2f} | {r['cap']} | {r['n_sims']} | {r['sequential']:.3f} | {r['peeking']:.3f} | {r['fixed']:.3f} |"
        )
    lines += [
        "",
        f'Power ("a better" found by {design.max_rounds} rounds) and rounds used:',
        "",
        "| p_a | p_b | rounds' rule: power | its mean rounds | fixed design: power | its rounds |",
        "|---:|---:|---:|---:|---:|---:|",
    ]
    for r in power_rows:
        lines.append(
            f"| {r['p_a']:.2f} | {r['p_b']:.2f} | {r['sequential_power']:.2f} | {r['sequential_rounds']:.1f} "
            f"| {r['fixed_power']:.2f} | {r['fixed_rounds']:.0f} |"
        )
    return "\n".join(lines) + "\n"
