"""How the reproduced tables write numbers as text, and their CSV files.

A missing number is an empty cell, never "nan": a reader of the table should see that
there is no value, not a computation gone wrong.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Callable, Mapping, Sequence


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
        writer.writerow(
            {
                col: format_number(row[col], digits(col))
                if isinstance(row[col], float) or row[col] is None
                else row[col]
                for col in columns
            }
        )
    return buf.getvalue()
