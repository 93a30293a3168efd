"""What every reproduced table shares, in four steps:

* ``records``: reading the per-seed eval.json files and grouping them into cells, one
  record per training seed;
* ``seeds``: a cell's success over its seeds (mean ± std of the per-seed rates, the
  Wilson interval over every trial pooled), the thesis's number beside it, and two cells
  paired on their shared trials;
* ``text``: numbers as text and the CSV files;
* ``markdown``: the Markdown cells, rows and notes (imported as a module: ``md.row``).

A chapter's table module keeps only what is its own: its columns, its thesis numbers,
its extra statistics and the words of its notes.
"""

from reap.core.tables.records import group_by_seed, group_by_variant, load_eval, require_evals
from reap.core.tables.seeds import (
    SUCCESS_COLUMNS,
    SuccessOverSeeds,
    agree_on_shared_prefix,
    mean_std,
    paired_cells,
    success_columns,
    success_over_seeds,
    success_rate,
    successes_by_seed,
    versus_thesis,
)
from reap.core.tables.text import csv_text, format_number

__all__ = [
    "SUCCESS_COLUMNS",
    "SuccessOverSeeds",
    "csv_text",
    "format_number",
    "group_by_seed",
    "group_by_variant",
    "load_eval",
    "mean_std",
    "paired_cells",
    "require_evals",
    "success_columns",
    "success_over_seeds",
    "success_rate",
    "successes_by_seed",
    "agree_on_shared_prefix",
    "versus_thesis",
]
