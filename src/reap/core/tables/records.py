"""Reading the per-seed eval.json files a table is made from, and grouping them into cells."""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Mapping, Sequence

import numpy as np


def require_evals(eval_paths: Sequence, what: str) -> None:
    """Refuse (naming ``what``) a table of no eval.json files: that is a rule that lost its
    inputs, not an empty table."""
    if not eval_paths:
        raise ValueError(f"{what}: no eval.json files given")


def load_eval(path: str | os.PathLike, required: Sequence[str], name: str = "eval.json") -> dict:
    """One eval.json (or another per-seed record, ``name`` in the errors), checked to hold
    the ``required`` keys; its path is kept as ``_path``.

    Its per-trial ``successes`` are what every table and test reads; a record without
    trials, or whose ``success_rate`` disagrees with them, is an error naming the file.
    """
    with open(path, encoding="utf-8") as fh:
        record = json.load(fh)
    missing = [k for k in required if k not in record]
    if missing:
        raise ValueError(f"{path}: {name} lacks {', '.join(missing)}")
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


def group_by_seed(
    records: Iterable[Mapping], keys: Sequence[str], name: str = "eval.json"
) -> dict[tuple, dict[int, Mapping]]:
    """Records grouped by their values of ``keys`` (a task and a pipeline, say), each group
    as {seed: record} in the order the records came.

    Where a cell is named by two fields rather than a variant.  A second record for one
    seed is an error naming its file: it would count that seed twice.
    """
    groups: dict[tuple, dict[int, Mapping]] = {}
    for rec in records:
        cell = tuple(rec[k] for k in keys)
        seeds = groups.setdefault(cell, {})
        seed = int(rec["seed"])
        if seed in seeds:
            raise ValueError(f"{rec['_path']}: a second {name} for {' '.join(map(str, cell))} seed {rec['seed']}")
        seeds[seed] = rec
    return groups
