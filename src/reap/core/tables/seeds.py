"""A table cell's statistics over training seeds: each seed's success rate, their mean ± std,
the Wilson interval over every trial pooled, the thesis's number beside it, and two cells
paired on the trials they share.

Each chapter reports success the same way: the spread between training runs is the
standard deviation of the per-seed rates (ddof 1), while the interval pools the trials of
all seeds (so it ignores that spread; the notes under each table say so).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from reap.core.stats import paired_comparison, wilson_interval


def success_rate(successes) -> float:
    """Fraction of successes; NaN for no trials."""
    return float(np.mean(successes)) if len(successes) else math.nan


def mean_std(values) -> tuple[float, float]:
    """Mean and sample standard deviation (ddof 1) over seeds, NaNs left out; NaN where undefined."""
    v = np.asarray([x for x in values if not math.isnan(x)], dtype=float)
    if v.size == 0:
        return math.nan, math.nan
    return float(v.mean()), (float(v.std(ddof=1)) if v.size > 1 else math.nan)


# The columns of a cell's success in the tables' CSVs, in this order (``success_columns``).
SUCCESS_COLUMNS = ("success_mean", "success_std", "ci95_low", "ci95_high")


def success_columns(suffix: str = "") -> list[str]:
    """The success columns of a CSV, each name ending in ``suffix`` ("_pct" for percentages)."""
    return [f"{name}{suffix}" for name in SUCCESS_COLUMNS]


@dataclass(frozen=True)
class SuccessOverSeeds:
    """One cell's success: its records' seeds and trial counts, the mean ± std of the per-seed
    rates and the Wilson 95% interval over all their trials (in the unit asked for)."""

    seeds: tuple[int, ...]
    trials: tuple[int, ...]  # per seed, in the records' order
    successes: int  # over every trial of every seed
    mean: float
    std: float  # NaN for one seed
    ci_low: float
    ci_high: float

    def columns(self, suffix: str = "") -> dict[str, float]:
        """The row's success columns (``success_columns``): mean, std, interval."""
        values = (self.mean, self.std, self.ci_low, self.ci_high)
        return dict(zip(success_columns(suffix), values, strict=True))

    @property
    def total(self) -> int:
        return sum(self.trials)

    def seeds_text(self) -> str:
        """'0;1;2': the seeds as a CSV cell."""
        return ";".join(map(str, self.seeds))

    def trials_span(self) -> str:
        """'10', or '8-10' where the seeds ran different numbers of trials."""
        low, high = min(self.trials), max(self.trials)
        return str(low) if low == high else f"{low}-{high}"

    def trials_listed(self) -> str:
        """'10', or every count that occurs, as text sorted and ';'-joined ('10;8')."""
        return ";".join(sorted({str(n) for n in self.trials}))


def success_over_seeds(records: Iterable[Mapping], scale: float = 1.0) -> SuccessOverSeeds:
    """The success of one cell's eval records (one per seed, each with its 0/1 ``successes``).

    ``scale`` 100 gives percentages: each seed's rate is scaled before the mean and spread
    are taken, so they are those of the percentages themselves.
    """
    records = list(records)
    rates = [success_rate(r["successes"]) * scale for r in records]
    mean, std = mean_std(rates)
    trials = tuple(len(r["successes"]) for r in records)
    k = int(sum(int(s) for r in records for s in r["successes"]))
    low, high = wilson_interval(k, sum(trials))
    return SuccessOverSeeds(
        seeds=tuple(int(r["seed"]) for r in records),
        trials=trials,
        successes=k,
        mean=mean,
        std=std,
        ci_low=low * scale,
        ci_high=high * scale,
    )


def versus_thesis(mean: float, thesis: float | None) -> float | None:
    """Reproduced minus the thesis's number; None where the thesis gives none."""
    return None if thesis is None or math.isnan(mean) else mean - thesis


def successes_by_seed(records: Iterable[Mapping]) -> dict[int, list]:
    """{seed: per-trial successes} of one cell's records: what a paired comparison reads."""
    return {int(r["seed"]): r["successes"] for r in records}


def paired_cells(records: Iterable[Mapping], others: Iterable[Mapping]) -> dict:
    """``reap.core.stats.paired_comparison`` of two cells on the seeds and trials they share
    (where the two ran different numbers of evaluation rounds, the scenes both ran: rounds are
    prefixes of one scene order, reap.core.rounds)."""
    a, b = successes_by_seed(records), successes_by_seed(others)
    n = min(len(v) for v in (*a.values(), *b.values()))
    return paired_comparison({s: v[:n] for s, v in a.items()}, {s: v[:n] for s, v in b.items()})


def agree_on_shared_prefix(sequences: Iterable[Sequence]) -> bool:
    """Whether per-scene sequences (scene hashes, initial states) agree on the scenes all of them
    ran: models evaluated in different numbers of rounds share the first rounds' scenes."""
    sequences = [list(s) for s in sequences]
    if not sequences:
        return True
    n = min(len(s) for s in sequences)
    return len({tuple(s[:n]) for s in sequences}) == 1
