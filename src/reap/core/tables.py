"""What every reproduced table shares: reading the per-seed eval.json files, the statistics
over seeds, the interval it reports and how numbers are written."""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Callable, Iterable, Mapping, Sequence

import numpy as np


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


def load_eval(path: str | os.PathLike, required: Sequence[str]) -> dict:
    """One eval.json, checked to hold the ``required`` keys; its path is kept as ``_path``.

    Its per-trial ``successes`` are what every table and test reads; a record without
    trials, or whose ``success_rate`` disagrees with them, is an error naming the file.
    """
    with open(path, encoding="utf-8") as fh:
        record = json.load(fh)
    missing = [k for k in required if k not in record]
    if missing:
        raise ValueError(f"{path}: eval.json lacks {', '.join(missing)}")
    if "successes" in record:
        successes = record["successes"]
        if not isinstance(successes, list) or not successes:
            raise ValueError(f"{path}: eval.json has no trials (successes is {successes!r})")
        if any(s not in (0, 1) for s in successes):
            raise ValueError(f"{path}: successes must be 0/1 or true/false")
        rate = record.get("success_rate")
        if rate is not None and not math.isclose(float(rate), float(np.mean(successes)), abs_tol=1e-9):
            raise ValueError(
                f"{path}: success_rate {rate} disagrees with its {len(successes)} successes "
                f"(mean {float(np.mean(successes)):.6g})"
            )
    record["_path"] = str(path)
    return record


def group_by_variant(records: Iterable[Mapping], order: Sequence[str] = (), what: str = "variant") -> dict[str, list]:
    """Records grouped by their ``variant``, each group sorted by seed; one record per seed.

    Groups come in ``order`` (the thesis's row order), then any others by name.
    """
    groups: dict[str, list] = {}
    for rec in records:
        groups.setdefault(str(rec["variant"]), []).append(rec)
    for variant, recs in groups.items():
        seeds = [int(r["seed"]) for r in recs]
        if len(set(seeds)) != len(seeds):
            raise ValueError(f"{what} {variant}: more than one eval.json for a seed: {sorted(seeds)}")
        recs.sort(key=lambda r: int(r["seed"]))
    order = list(order)
    return dict(sorted(groups.items(), key=lambda kv: (order.index(kv[0]) if kv[0] in order else len(order), kv[0])))


def success_rate(successes) -> float:
    """Fraction of successes; NaN for no trials."""
    return float(np.mean(successes)) if len(successes) else math.nan


def mean_std(values) -> tuple[float, float]:
    """Mean and sample standard deviation (ddof 1) over seeds, NaNs left out; NaN where undefined."""
    v = np.asarray([x for x in values if not math.isnan(x)], dtype=float)
    if v.size == 0:
        return math.nan, math.nan
    return float(v.mean()), (float(v.std(ddof=1)) if v.size > 1 else math.nan)
