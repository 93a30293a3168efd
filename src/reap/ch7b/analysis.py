"""Chapter 7b outputs: Tables 7.2 and 7.3.

Table 7.2 (simulation): each pipeline's success with the target pixel drawn on the image
and given as coordinates, beside the thesis's simulated numbers.  Table 7.3 has the
thesis's real-robot layout (distance map, pixel drawn, pixel coordinates); its thesis
column is the robot's, and the reproduction beside it is simulation, labelled so.
Per cell: mean ± std over seeds, a Wilson interval over all trials, and the failures split
into "wrong mushroom" (another mock-up picked) and "missed".

Beside each seed's success, what its features determine (``reap.ch7b.readout``): the
held-out R^2 of a linear readout of the target pixel from the embedding the head is given.
A seed whose features do not locate the target cannot pick it, whatever its loss says.

Pairs on the shared trials (``reap.core.stats``: sign-flip test over scenes, crossed seed x
scene bootstrap interval): in each
goal mode ModifiedDP against DP (finding 6 is the coordinates pair), and DP against DP
without frames (how much the camera image adds to the pixel).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence

import numpy as np

from reap.core import tables
from reap.core.io import atomic_write_text
from reap.core.tables import markdown as md

MODES = ("map", "drawn", "coords")
MODE_LABEL = {"map": "Distance map", "drawn": "Pixel drawn", "coords": "Pixel coordinates"}
PIPELINES = ("DPWithoutFrames", "DP", "ModifiedDP")
PIPELINE_LABEL = {"DPWithoutFrames": "DP without frames", "DP": "DP", "ModifiedDP": "ModifiedDP"}
# Thesis Table 7.2 (40 simulated trials) and Table 7.3 (50 real-robot trials).
THESIS_TABLE_7_2 = {
    "DPWithoutFrames": {"drawn": 0.55, "coords": 0.225},
    "DP": {"drawn": 0.975, "coords": 0.125},
    "ModifiedDP": {"drawn": 0.925, "coords": 0.875},
}
THESIS_TABLE_7_3 = {
    "DP": {"map": 0.92, "drawn": 0.60, "coords": 0.20},
    "ModifiedDP": {"map": 0.84, "drawn": 0.58, "coords": 0.88},
}
PAIRS = (("ModifiedDP", "DP"), ("DP", "DPWithoutFrames"))  # (pipeline, the one it is compared with)
EVAL_KEYS = ("pipeline", "mode", "seed", "successes", "outcomes", "scene_sha256")
READOUT_KEYS = ("pipeline", "mode", "seed", "target_pixel_r2")

CSV_COLUMNS = [
    "pipeline",
    "mode",
    "n_seeds",
    "trials_per_seed",
    *tables.SUCCESS_COLUMNS,
    "wrong_mushroom_rate",
    "missed_rate",
    "thesis_sim",
    "thesis_real",
    "target_x_r2",
    "target_y_r2",
]
PAIR_COLUMNS = [
    "mode",
    "pipeline",
    "versus",
    "difference",
    "ci95_low",
    "ci95_high",
    "only_this",
    "only_other",
    "paired_p",
]


def _group(eval_paths) -> dict[tuple[str, str], dict[int, dict]]:
    groups = tables.group_by_seed((tables.load_eval(path, EVAL_KEYS) for path in eval_paths), ("pipeline", "mode"))
    scenes = [r["scene_sha256"] for seeds in groups.values() for r in seeds.values()]
    if not tables.agree_on_shared_prefix(scenes):  # on the trials all ran (some may have run more rounds)
        raise ValueError("the evaluations were not rolled out on the same scenes (their scene_sha256 differ)")
    return groups


def _rate(outcomes, what: str) -> float:
    return float(np.mean([o == what for o in outcomes])) if outcomes else math.nan


def _readouts(paths) -> dict[tuple[str, str], dict[int, dict]]:
    records = (tables.load_eval(path, READOUT_KEYS, name="readout.json") for path in paths)
    return tables.group_by_seed(records, ("pipeline", "mode"), name="readout.json")


def _mean_readout(seeds: Mapping[int, Mapping], axis: str) -> float:
    return float(np.mean([r["target_pixel_r2"][axis] for r in seeds.values()])) if seeds else math.nan


def summarise(
    eval_paths: Sequence[str | os.PathLike], readout_paths: Sequence[str | os.PathLike] = ()
) -> tuple[list[dict], list[dict]]:
    """(cells, pairs): one row per pipeline and goal mode, one per compared pair; a cell's
    ``seeds`` holds each seed's success and, given its readout.json, the target readout."""
    groups = _group(eval_paths)
    readouts = _readouts(readout_paths)
    known = [(p, m) for p in PIPELINES for m in MODES if (p, m) in groups]
    rows = []
    for pipeline, mode in known + sorted(set(groups) - set(known)):
        seeds, seed_readouts = groups[(pipeline, mode)], readouts.get((pipeline, mode), {})
        success = tables.success_over_seeds(seeds.values())
        outcomes = [o for r in seeds.values() for o in r["outcomes"]]
        rows.append(
            {
                "pipeline": pipeline,
                "mode": mode,
                "n_seeds": len(seeds),
                "trials_per_seed": success.trials_listed(),
                **success.columns(),
                "wrong_mushroom_rate": _rate(outcomes, "wrong mushroom"),
                "missed_rate": _rate(outcomes, "missed"),
                "thesis_sim": THESIS_TABLE_7_2.get(pipeline, {}).get(mode),
                "thesis_real": THESIS_TABLE_7_3.get(pipeline, {}).get(mode),
                "target_x_r2": _mean_readout(seed_readouts, "x"),
                "target_y_r2": _mean_readout(seed_readouts, "y"),
                "seeds": {
                    seed: {
                        "success": float(np.mean(r["successes"])),
                        "readout": seed_readouts.get(seed, {}).get("target_pixel_r2"),
                    }
                    for seed, r in seeds.items()
                },
            }
        )
    pairs = []
    for mode in MODES:
        for this, other in PAIRS:
            a, b = groups.get((this, mode)), groups.get((other, mode))
            if not (a and b):
                continue
            pair = tables.paired_cells(a.values(), b.values())
            pairs.append(
                {
                    "mode": mode,
                    "pipeline": this,
                    "versus": other,
                    "difference": pair["difference"],
                    "ci95_low": pair["ci_low"],
                    "ci95_high": pair["ci_high"],
                    "only_this": pair["only_a"],
                    "only_other": pair["only_b"],
                    "paired_p": pair["p_value"],
                }
            )
    return rows, pairs


def _pct(value) -> str:
    """A percentage to the thesis's precision: 97.5% stays 97.5%, 0.55 is 55%."""
    return md.percent(value, decimals=1)


def _cell(row: Mapping | None) -> str:
    if row is None:
        return md.DASH
    failures = f"wrong {_pct(row['wrong_mushroom_rate'])}, missed {_pct(row['missed_rate'])}"
    return md.success_percent(
        row["success_mean"], row["success_std"], row["ci95_low"], row["ci95_high"], decimals=1, note=f"; {failures}"
    )


def _grid(rows, modes, thesis: Mapping, thesis_label: str, title: str) -> list[str]:
    by = {(r["pipeline"], r["mode"]): r for r in rows}
    pipelines = [
        p for p in dict.fromkeys(r["pipeline"] for r in rows) if p in thesis or any((p, m) in by for m in modes)
    ]
    head = " | ".join(f"{MODE_LABEL[m]} (reproduced, sim) | {MODE_LABEL[m]} ({thesis_label})" for m in modes)
    lines = [title, "", f"| Pipeline | {head} |", "|---|" + "---:|---:|" * len(modes)]
    for p in pipelines:
        if not any((p, m) in by for m in modes):
            continue
        cells = [c for m in modes for c in (_cell(by.get((p, m))), _pct(thesis.get(p, {}).get(m)))]
        lines.append(md.row([PIPELINE_LABEL.get(p, p), *cells]))
    return lines


def _readout_lines(rows: Sequence[Mapping]) -> list[str]:
    """Per seed: its success beside the held-out R^2 of the target pixel read from its features."""
    cells = [(r, seed, s) for r in rows for seed, s in r["seeds"].items() if s["readout"] is not None]
    if not cells:
        return []
    lines = [
        "",
        (
            "**What each seed's features determine**: held-out R² of a linear (ridge) readout of the target "
            "pixel from the embedding the head is given (1: the target's position is a linear function of it; "
            "0 or below: it is not there). A coordinates pipeline is given the pixel, so its R² is near 1 "
            "wherever the training windows suffice to fit the readout."
        ),
        "",
        "| Pipeline | Goal mode | Seed | Target x R² | Target y R² | Picked |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for r, seed, s in cells:
        label = PIPELINE_LABEL.get(r["pipeline"], r["pipeline"])
        x, y = (f"{s['readout'][k]:.2f}" for k in ("x", "y"))
        lines.append(md.row([label, MODE_LABEL.get(r["mode"], r["mode"]), str(seed), x, y, _pct(s["success"])]))
    return lines


def _md_text(rows: Sequence[Mapping], pairs: Sequence[Mapping]) -> str:
    lines = _grid(
        rows, ("drawn", "coords"), THESIS_TABLE_7_2, "thesis, sim",
        "**Table 7.2** Success of the goal-conditioned pipelines in the simulated mushroom-picking task, "
        "with the target pixel drawn on the image or given as coordinates, beside the thesis's simulation.",
    )  # fmt: skip
    lines += [""] + _grid(
        rows, ("map", "drawn", "coords"), THESIS_TABLE_7_3, "thesis, real robot",
        "**Table 7.3** (the thesis's real-robot layout) The same pipelines with the distance-map channel too. "
        "The thesis's numbers are the real robot's; the reproduction beside them is simulation.",
    )  # fmt: skip
    if pairs:
        lines += ["", "**Pairs on the same trials**:", ""]
        lines += md.pairs_head("Goal mode", "Only first / only second picked")
        for r in pairs:
            label = (
                f"{PIPELINE_LABEL.get(r['pipeline'], r['pipeline'])} − {PIPELINE_LABEL.get(r['versus'], r['versus'])}"
            )
            lines.append(
                md.pair_row(
                    MODE_LABEL.get(r["mode"], r["mode"]), label, r["difference"], r["ci95_low"], r["ci95_high"],
                    r["only_this"], r["only_other"], r["paired_p"],
                )
            )  # fmt: skip
    lines += _readout_lines(rows)
    seeds, trials = md.seeds_and_trials(rows, "trials_per_seed")
    lines += [
        "",
        (
            f"Reproduced: mean ± sample standard deviation (ddof = 1) over {seeds} training "
            f"seed(s) of each seed's success over {trials} trials; in brackets the Wilson 95% interval "
            "over all trials pooled and the failures split into picking another mock-up (wrong) and picking none "
            "within the time limit (missed). Every pipeline meets the same seeded scenes (checked by their hash), "
            "so pairs are compared scene by scene: the sign-flip test over scenes (each scene's mean over seeds "
            "of the paired difference), the interval resampling seeds and scenes as crossed factors (Owen's "
            "pigeonhole bootstrap). Thesis: Table 7.2 (40 simulated "
            "trials), Table 7.3 (50 real-robot trials)."
        ),
        "",
    ]
    return "\n".join(lines)


def make_tables(
    eval_paths: Sequence[str | os.PathLike], out_csv, out_pairs_csv, out_md, readout_paths=()
) -> tuple[list, list]:
    """Tables 7.2 and 7.3 from per-seed eval.json files (and, beside them, each seed's
    readout.json): cells CSV, pairs CSV, Markdown."""
    tables.require_evals(eval_paths, "make_tables")
    rows, pairs = summarise(eval_paths, readout_paths)
    atomic_write_text(out_csv, tables.csv_text(rows, CSV_COLUMNS, lambda col: 4))
    atomic_write_text(out_pairs_csv, tables.csv_text(pairs, PAIR_COLUMNS, lambda col: 4))
    atomic_write_text(out_md, _md_text(rows, pairs))
    return rows, pairs
