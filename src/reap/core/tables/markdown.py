"""The Markdown of the reproduced tables: cells, rows and the notes under them.

A missing number is written as a dash, never "nan": a reader of the table should see
that there is no value, not a computation gone wrong.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

from reap.core.tables.text import format_number

DASH = "—"


def number(value, digits: int) -> str:
    """`value` with `digits` decimals, a dash where there is none."""
    return format_number(value, digits) or DASH


def signed(value, digits: int) -> str:
    """A difference with its sign ('+0.12', '-3.0'), a dash where there is none."""
    return DASH if value is None else f"{value:+.{digits}f}"


def count(value) -> str:
    """A whole number with thousands separators ('1,234,567'), a dash where there is none."""
    return DASH if value is None else f"{int(value):,}"


def plus_minus(mean, std, digits: int) -> str:
    """'mean ± std', or the mean alone where there is no spread (one seed)."""
    spread = format_number(std, digits)
    return f"{format_number(mean, digits)} ± {spread}" if spread else format_number(mean, digits)


def interval(low, high, digits: int) -> str:
    """'low–high' (an en dash between the bounds)."""
    return f"{format_number(low, digits)}–{format_number(high, digits)}"


def percent(value, decimals: int = 0) -> str:
    """A fraction as a percentage with up to `decimals` places ('97.5%', '55%'), a dash where there is none."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return DASH
    text = f"{100 * value:.{decimals}f}"
    return (text.removesuffix("." + "0" * decimals) if decimals else text) + "%"


def success_percent(mean: float, std: float, low: float, high: float, *, decimals: int = 0, note: str = "") -> str:
    """'80 ± 5% (61%–92%)': success over seeds as whole percentages, the pooled interval in brackets
    (its bounds to `decimals` places), `note` after the interval inside them."""
    spread = "" if math.isnan(std) else f" ± {100 * std:.0f}"
    return f"{100 * mean:.0f}{spread}% ({percent(low, decimals)}–{percent(high, decimals)}{note})"


def row(cells: Iterable[str]) -> str:
    """One Markdown table row."""
    return "| " + " | ".join(cells) + " |"


def pairs_head(first: str, counts: str) -> list[str]:
    """The head of a table of paired comparisons (rows by ``pair_row``): ``first`` heads the
    rows' labels, ``counts`` the trials only one of the pair solved."""
    return [
        row([first, "Pair", "Δ success (bootstrap 95% CI)", counts, "sign-flip p (scenes)"]),
        "|---|---|---:|---:|---:|",
    ]


def pair_row(label: str, pair: str, difference: float, low: float, high: float, only_a, only_b, p: float) -> str:
    """One paired comparison: the difference in success and its interval in percentage points
    ('+12 pp (-3 to +20)'), the trials only the first / only the second solved, the test's p."""
    points = f"{100 * difference:+.0f} pp ({100 * low:+.0f} to {100 * high:+.0f})"
    return row([label, pair, points, f"{only_a} / {only_b}", f"{p:.3g}"])


def paragraphs(notes: Iterable[str]) -> list[str]:
    """Notes under a table as lines, each followed by the blank line that ends a paragraph."""
    return [line for note in notes for line in (note, "")]


def slashed(values: Iterable) -> str:
    """The distinct values, sorted, as '1/2/3' (how many seeds or trials the rows had)."""
    return "/".join(map(str, sorted(set(values))))


def seeds_and_trials(rows: Iterable, trials_key: str) -> tuple[str, str]:
    """How many seeds and trials per seed the rows had, as '1/3' and '10/50' (for a table's notes);
    ``trials_key`` is the column of ';'-joined trial counts."""
    rows = list(rows)
    return slashed(r["n_seeds"] for r in rows), slashed(t for r in rows for t in str(r[trials_key]).split(";"))
