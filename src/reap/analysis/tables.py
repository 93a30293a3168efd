"""What every reproduced table shares: the interval it reports and how numbers are written."""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Callable, Mapping, Sequence

Z_95 = 1.959963984540054


def wilson_interval(successes: int, n: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion, as fractions in [0, 1]."""
    if n <= 0:
        return (math.nan, math.nan)
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def format_number(value, digits: int) -> str:
    """`value` with `digits` decimals; empty for a missing value or NaN."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    return f"{value:.{digits}f}"


def csv_text(rows: Sequence[Mapping], columns: Sequence[str], digits: Callable[[str], int]) -> str:
    """CSV of `rows`; floats (and missing values) written with `digits(column)` decimals."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(columns), lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({col: format_number(row[col], digits(col)) if isinstance(row[col], float) or row[col] is None
                         else row[col] for col in columns})
    return buf.getvalue()
