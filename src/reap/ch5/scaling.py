"""The chapter-5 data-scaling study: success against the number of demonstrations.

Table 5.1 is measured at one data size.  Whether its ordering (VQ ahead of the plain
encoder) is a property of the architectures or of the amount of data is a question of
how success grows with data, so the study trains the same variants on the first N of its
own demonstrations for several N (three seeds each, the config's own parameters, a fixed
number of epochs: larger N also means more optimiser steps) and rolls them out on the
Table 5.1 trials.

Outputs: ``fig_5_scaling.{png,pdf}`` (success on mock-ups 1-4 and on the held-out
mock-up 5 against N, mean ± std over seeds) and ``scaling.csv`` (one row per variant and
N).  Where exactly two variants are compared, each N also gets the project's paired test
(``reap.core.stats.paired_comparison``: the sign-flip test over the shared trials, each
trial's mean over seeds of the paired difference, since every seed meets the same trial)
and McNemar's counts of the (seed, trial) pairs only one variant solved.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence

import numpy as np

from reap.ch5.analysis import split_rates
from reap.core.figures import save_figure
from reap.core.io import atomic_write_text
from reap.core.stats import paired_comparison
from reap.core.tables import csv_text, mean_std, success_rate, successes_by_seed

COLUMNS = [
    "variant",
    "n_demonstrations",
    "n_seeds",
    "trials_per_seed",
    "success_mean",
    "success_std",
    "seen_mean",
    "seen_std",
    "held_out_mean",
    "held_out_std",
    "paired_vs",
    "only_this",
    "only_other",
    "paired_p",
]


def _load(path) -> dict:
    with open(path, encoding="utf-8") as fh:
        rec = json.load(fh)
    for key in ("variant", "seed", "successes", "mockup_ids", "n_demonstrations"):
        if rec.get(key) is None:
            raise ValueError(f"{path}: eval.json lacks {key}")
    return rec


def summarise_scaling(eval_paths: Sequence[str | os.PathLike]) -> list[dict]:
    """One row per (variant, N): success over seeds, on mock-ups 1-4 and 5, and the paired test."""
    groups: dict[tuple[str, int], list[dict]] = {}
    for path in eval_paths:
        rec = _load(path)
        groups.setdefault((str(rec["variant"]), int(rec["n_demonstrations"])), []).append(rec)
    variants = list(dict.fromkeys(v for v, _ in sorted(groups, key=lambda k: (k[1], k[0]))))
    rows = []
    for (variant, n), recs in sorted(groups.items(), key=lambda kv: (variants.index(kv[0][0]), kv[0][1])):
        recs.sort(key=lambda r: int(r["seed"]))
        seen, held = split_rates(recs)
        row = {
            "variant": variant,
            "n_demonstrations": n,
            "n_seeds": len(recs),
            "trials_per_seed": len(recs[0]["successes"]),
        }
        row["success_mean"], row["success_std"] = mean_std([success_rate(r["successes"]) for r in recs])
        row["seen_mean"], row["seen_std"] = mean_std(seen)
        row["held_out_mean"], row["held_out_std"] = mean_std(held)
        row.update(paired_vs="", only_this=None, only_other=None, paired_p=None)
        rows.append(row)
    if len(variants) == 2:
        first, second = variants
        for row in rows:
            if row["variant"] != second:
                continue
            mine = successes_by_seed(groups[(second, row["n_demonstrations"])])
            other = successes_by_seed(groups.get((first, row["n_demonstrations"]), []))
            if not set(mine) & set(other):
                continue
            pair = paired_comparison(mine, other)
            row.update(paired_vs=first, only_this=pair["only_a"], only_other=pair["only_b"], paired_p=pair["p_value"])
    return rows


def make_scaling_figure(eval_paths, out_png, out_pdf, out_csv) -> list[dict]:
    """Fig 5.scaling and its CSV (each written atomically)."""
    from matplotlib.figure import Figure
    from matplotlib.ticker import NullFormatter

    rows = summarise_scaling(eval_paths)
    if not rows:
        raise ValueError("make_scaling_figure: no eval.json files given")
    atomic_write_text(out_csv, csv_text(rows, COLUMNS, lambda col: 4))
    fig = Figure(figsize=(9.0, 3.8), layout="constrained")
    axes = fig.subplots(1, 2, sharey=True)
    for ax, (key, title) in zip(axes, (("seen", "Training mock-ups 1–4"), ("held_out", "Held-out mock-up 5"))):
        for variant in dict.fromkeys(r["variant"] for r in rows):
            mine = [r for r in rows if r["variant"] == variant]
            n = [r["n_demonstrations"] for r in mine]
            mean = np.array([r[f"{key}_mean"] for r in mine], float)
            std = np.nan_to_num(np.array([r[f"{key}_std"] for r in mine], float))
            ax.errorbar(n, mean, yerr=std, marker="o", capsize=3, label=variant)
        ax.set_xscale("log")
        ax.set_xticks(sorted({r["n_demonstrations"] for r in rows}))
        ax.set_xticklabels([str(v) for v in sorted({r["n_demonstrations"] for r in rows})])
        ax.xaxis.set_minor_formatter(NullFormatter())  # only the data sizes are labelled
        ax.set_xlabel("recorded demonstrations (training + validation)")
        ax.set_title(title)
        ax.set_ylim(-0.05, 1.05)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("success rate (mean ± std over seeds)")
    axes[0].legend(loc="lower right")
    seeds = sorted({r["n_seeds"] for r in rows})
    trials = sorted({r["trials_per_seed"] for r in rows})
    fig.suptitle(
        f"Chapter 5 data scaling: {', '.join(map(str, seeds))} seeds × "
        f"{', '.join(map(str, trials))} shared trials per point (simulated xArm6)",
        fontsize=10,
    )
    save_figure(fig, out_png, out_pdf)
    return rows
