"""Chapter 6's tables: Table 6.2 (success of yolo-vs, cnn-c2f, vq-norec, vq-rec and the
image-free baselines beside the thesis's numbers) and the failure-cause breakdown (x-y vs z).

Inputs are the eval.json files reap.ch6.evaluate writes, one per approach and seed.
Nothing here trains or rolls out.  The failure causes are counted after every record is
relabelled against the grasp envelope measured in the same run (envelope.json,
``reap.ch6.causes``).  The figures are ``reap.ch6.figures`` (Figs 6.8, 6.9) and
``reap.ch6.tsne`` (Fig 6.10).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence

import numpy as np

from reap.ch6.causes import CAUSES, PROVISIONAL, FailureTolerances, count_causes, load_tolerances, relabel_causes
from reap.ch6.servoing import CLUSTER_SIZES
from reap.core import tables
from reap.core.io import atomic_write_text
from reap.core.stats import paired_comparison, paired_verdict
from reap.core.tables import markdown as md

# Thesis Table 6.2: (vector quantisation, image reconstruction, success rate over 50 real trials).
# The table's VQ and reconstruction columns come from the evaluated models (eval.json "architecture"),
# not from here: a variant whose config changes shows what it now is.
THESIS_TABLE_6_2 = {
    "yolo-vs": ("N/A", "N/A", 0.78),
    "cnn-c2f": ("No", "No", 0.84),
    "vq-norec": ("Yes", "No", 0.90),
    "vq-rec": ("Yes", "Yes", 1.00),
}
LEARNED = ("cnn-c2f", "vq-norec", "vq-rec")
# The image-free row every approach must beat to show it uses the image (reap.ch6.predictors).
REFERENCE_BASELINE = "straight-down"
VERSUS_KEYS = ("difference", "ci_low", "ci_high", "p_value", "verdict")  # of `versus_baseline`, in the CSV
VERSUS_COLUMNS = [f"vs_{REFERENCE_BASELINE}_{k}" for k in VERSUS_KEYS]

CSV_COLUMNS = [
    "approach",
    "vq",
    "reconstruction",
    "seeds",
    "n_seeds",
    "trials_per_seed",
    "trials_total",
    *tables.SUCCESS_COLUMNS,
    "thesis_success",
    "difference",
    *[f"success_n{n}" for n in CLUSTER_SIZES],
    "failures",
    *[f"failures_{c}" for c in CAUSES],
    "mean_abs_z_error_mm",
    "mean_xy_error_mm",
    "parameters",
    "inference_ms_batch1",
    *VERSUS_COLUMNS,
]
CAUSE_COLUMNS = [
    "approach",
    "trials_total",
    "failures",
    *[f"failures_{c}" for c in CAUSES],
    "share_z",
    "failed_mean_abs_z_error_mm",
    "failed_mean_xy_error_mm",
    "failed_too_high",
    "failed_too_low",
    "xy_tolerance_mm",
    "z_above_tolerance_mm",
    "z_below_tolerance_mm",
]


EVAL_KEYS = ("variant", "seed", "successes", "trial_results")


def _group(eval_paths) -> dict[str, list[dict]]:
    return tables.group_by_variant(
        (tables.load_eval(path, EVAL_KEYS) for path in eval_paths), order=list(THESIS_TABLE_6_2), what="approach"
    )


def _model_flag(recs, key: str) -> str:
    """ "Yes"/"No" for a learned model's ``vq`` or ``reconstruction`` (eval.json "architecture"), "N/A"
    for the detector pipeline, "" for records made before eval.json held them; seeds that
    disagree are an error naming the files."""
    values = {
        (
            "N/A"
            if r["architecture"]["kind"] in ("detector", "baseline")
            else ("Yes" if r["architecture"][key] else "No")
        )
        if "architecture" in r
        else ""
        for r in recs
    }
    if len(values) > 1:
        raise ValueError(f"seeds of one approach disagree on {key}: {[r['_path'] for r in recs]}")
    return values.pop()


def _trials(recs) -> list[dict]:
    return [t for r in recs for t in r["trial_results"]]


def versus_baseline(recs: Sequence[Mapping], baseline: Sequence[Mapping]) -> dict:
    """An approach against an image-free baseline on the same scenes (reap.core.stats): the
    difference in success, its crossed-bootstrap interval, the sign-flip p and the verdict.

    A baseline reads no image and no learned weights, so its rollouts are a pure function of
    the scene: its one evaluation stands for every seed of the approach, and each of the
    approach's (seed, scene) outcomes is paired with the baseline's outcome on that scene.
    """
    (base,) = baseline
    n = min(len(base["successes"]), *(len(r["successes"]) for r in recs))  # the trials both ran
    mine = {int(r["seed"]): list(r["successes"])[:n] for r in recs}
    theirs = dict.fromkeys(mine, list(base["successes"])[:n])
    pair = paired_comparison(mine, theirs)
    return {
        "difference": pair["difference"],
        "ci_low": pair["ci_low"],
        "ci_high": pair["ci_high"],
        "p_value": pair["p_value"],
        "verdict": paired_verdict(pair),
        "informative_scenes": pair["informative_scenes"],
        "scenes": pair["scenes"],
    }


def summarise(
    eval_paths: Sequence[str | os.PathLike], tolerances: FailureTolerances = PROVISIONAL
) -> tuple[list[dict], list[dict]]:
    """(Table 6.2 rows, failure-cause rows), one per approach, every failure's cause read
    against ``tolerances`` (the run's grasp envelope; `PROVISIONAL` where there is none).
    Each approach's row also holds its paired comparison with `REFERENCE_BASELINE` when that
    baseline is among the records and was rolled out on the same scenes."""
    rows, cause_rows = [], []
    limits = tolerances.as_record()
    groups = _group(eval_paths)
    reference = groups.get(REFERENCE_BASELINE)
    for variant, recs in groups.items():
        recs = [relabel_causes(r, tolerances) for r in recs]
        success = tables.success_over_seeds(recs)  # tables.load_eval refuses a seed without trials
        n = success.total
        thesis = THESIS_TABLE_6_2.get(variant)
        all_trials = _trials(recs)
        failed = [t for t in all_trials if not t["success"]]
        counts = count_causes(failed)
        row = {
            "approach": variant,
            "vq": _model_flag(recs, "vq"),
            "reconstruction": _model_flag(recs, "reconstruction"),
            "seeds": success.seeds_text(),
            "n_seeds": len(recs),
            "trials_per_seed": success.trials_span(),
            "trials_total": n,
            **success.columns(),
            "thesis_success": thesis[2] if thesis else None,
            "difference": tables.versus_thesis(success.mean, thesis[2] if thesis else None),
            "failures": len(failed),
            **{f"failures_{c}": counts[c] for c in CAUSES},
            "mean_abs_z_error_mm": float(np.mean([abs(t["z_error"]) for t in all_trials]) * 1e3),
            "mean_xy_error_mm": float(np.mean([t["xy_error"] for t in all_trials]) * 1e3),
            "parameters": (recs[0].get("parameters") or {}).get("total"),
            "inference_ms_batch1": float(
                np.mean(
                    [r["inference_ms_batch1"] for r in recs if r.get("inference_ms_batch1") is not None] or [math.nan]
                )
            ),
            "eval_seeds": sorted({int(r["eval_seed"]) for r in recs}),
        }
        for size in CLUSTER_SIZES:
            hits = [int(t["success"]) for t in all_trials if int(t["n_mushrooms"]) == size]
            row[f"success_n{size}"] = float(np.mean(hits)) if hits else None
        row.update(dict.fromkeys(VERSUS_COLUMNS))
        if reference and variant != REFERENCE_BASELINE and _same_scenes(recs, reference):
            versus = versus_baseline(recs, reference)
            row.update({column: versus[k] for column, k in zip(VERSUS_COLUMNS, VERSUS_KEYS)})
        rows.append(row)
        cause_rows.append(
            {
                "approach": variant,
                "trials_total": n,
                "failures": len(failed),
                **{f"failures_{c}": counts[c] for c in CAUSES},
                "share_z": counts["z"] / len(failed) if failed else None,
                "failed_mean_abs_z_error_mm": float(np.mean([abs(t["z_error"]) for t in failed]) * 1e3)
                if failed
                else None,
                "failed_mean_xy_error_mm": float(np.mean([t["xy_error"] for t in failed]) * 1e3) if failed else None,
                "failed_too_high": sum(1 for t in failed if t["z_error"] > 0),
                "failed_too_low": sum(1 for t in failed if t["z_error"] <= 0),
                "xy_tolerance_mm": limits["xy_mm"],
                "z_above_tolerance_mm": limits["z_above_mm"],
                "z_below_tolerance_mm": limits["z_below_mm"],
            }
        )
    return rows, cause_rows


def _same_scenes(recs: Sequence[Mapping], baseline: Sequence[Mapping]) -> bool:
    """Whether every record met the baseline's scenes: one evaluation seed (the trials are a
    prefix of one order, so the comparison reads those all of them ran: reap.core.rounds)."""
    return len({int(r["eval_seed"]) for r in [*recs, *baseline]}) == 1


def _digits(col: str) -> int:
    return 2 if col.endswith("_mm") or col.startswith("inference") else 4


def _causes_note(tolerances: FailureTolerances) -> str:
    """How Table 6.2 reads a failure's cause, with the thresholds it used and where they came from."""
    rule = "The error furthest beyond its threshold names the cause; a failure with both inside is other."
    if tolerances.provisional:
        return (
            "Failures are summed over seeds; a failure's cause is the true grasp-point error when servoing ended. "
            "No grasp envelope was given, so it is read against the fixed provisional thresholds, not the gripper's "
            f"measured envelope: {tolerances.describe()}. {rule}"
        )
    return (
        "Failures are summed over seeds; a failure's cause is the true grasp-point error when servoing ended, read "
        f"against the grasp envelope measured in this run: {tolerances.describe()}. {rule} Thresholds from the "
        f"{tolerances.source}."
    )


def _md(rows: Sequence[Mapping], cause_rows: Sequence[Mapping], tolerances: FailureTolerances = PROVISIONAL) -> str:
    lines = [
        (
            "**Table 6.2** Success rate in grasping and lifting the target mushroom (simulated gantry with a "
            "soft three-finger gripper, a simulated analogue of the thesis's real-robot trials), beside the "
            "thesis's numbers."
        ),
        "",
        (
            "| Approach | Vector quantisation | Image reconstruction | Success mean ± std | 95% CI | Thesis | Δ "
            "| Seeds × trials | Failures x–y / z / other | Parameters | Inference (ms) |"
        ),
        "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            md.row(
                [
                    r["approach"],
                    r["vq"] or md.DASH,
                    r["reconstruction"] or md.DASH,
                    md.plus_minus(r["success_mean"], r["success_std"], 2),
                    md.interval(r["ci95_low"], r["ci95_high"], 2),
                    md.number(r["thesis_success"], 2),
                    md.signed(r["difference"], 2),
                    f"{r['n_seeds']} × {r['trials_per_seed']}",
                    f"{r['failures_xy']} / {r['failures_z']} / {r['failures_other']}",
                    md.count(r["parameters"]),
                    md.number(r["inference_ms_batch1"], 1),
                ]
            )
        )
    eval_seeds = sorted({s for r in rows for s in r["eval_seeds"]})
    notes = [
        (
            "Success: the target is still held after the replayed twist and lift. Mean ± sample standard deviation "
            "(ddof = 1) over seeds of each seed's success rate; 95% CI: Wilson score interval over all trials of all "
            "seeds pooled. Thesis: Table 6.2, 50 real-robot trials (clusters of 2–5 mushrooms). Δ: reproduced mean − "
            "thesis."
        ),
        _causes_note(tolerances),
        (
            "Parameters: all trainable parameters (the VQ codebook, moved by EMA, is not counted). Inference: median "
            "wall time of one batch-1 prediction (5-frame history) on the evaluating machine's CPU; thesis: < 800 k "
            "parameters, ~20 ms."
        ),
    ]
    baselines = [r["approach"] for r in rows if r["approach"] not in THESIS_TABLE_6_2]
    if baselines:
        notes.append(
            f"{' and '.join(baselines)}: image-free baselines (not in the thesis) through the same servo loop and "
            "replay: straight down from the start, or to the centroid of the cluster's caps at the start, to the "
            "nominal grasp height (`reap.ch6.predictors`); deterministic, so one evaluation (seed 0)."
        )
    if len(eval_seeds) == 1:
        notes.append(f"Every approach and seed meets the same trials (evaluation seed {eval_seeds[0]}): paired.")
    lines += [""] + md.paragraphs(notes)
    lines += _versus_baseline_md(rows)
    lines += [
        f"**Failure causes** per approach (all seeds pooled; {tolerances.describe()}).",
        "",
        (
            "| Approach | Trials | Failures | x–y | z | other | z share | mean abs z error of failures (mm) "
            "| too high / too low |"
        ),
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for c in cause_rows:
        lines.append(
            md.row(
                [
                    c["approach"],
                    str(c["trials_total"]),
                    str(c["failures"]),
                    str(c["failures_xy"]),
                    str(c["failures_z"]),
                    str(c["failures_other"]),
                    md.number(c["share_z"], 2),
                    md.number(c["failed_mean_abs_z_error_mm"], 1),
                    f"{c['failed_too_high']} / {c['failed_too_low']}",
                ]
            )
        )
    return "\n".join(lines) + "\n"


def _versus_baseline_md(rows: Sequence[Mapping]) -> list[str]:
    """The paired comparison of every approach with the image-free reference baseline."""
    key = f"vs_{REFERENCE_BASELINE}_"
    compared = [r for r in rows if r.get(key + "verdict") is not None]
    if not compared:
        return []
    lines = [
        (
            f"**Against {REFERENCE_BASELINE}** (the image-free baseline, on the same scenes): does the approach "
            "earn its success from the image?"
        ),
        "",
        "| Approach | Δ success | 95% CI | p | Verdict |",
        "|---|---:|---:|---:|---|",
    ]
    for r in compared:
        lines.append(
            md.row(
                [
                    r["approach"],
                    md.signed(r[key + "difference"], 2),
                    md.interval(r[key + "ci_low"], r[key + "ci_high"], 2),
                    md.number(r[key + "p_value"], 3),
                    r[key + "verdict"],
                ]
            )
        )
    note = (
        "Paired sign-flip test over scenes and the crossed (seeds x scenes) bootstrap interval "
        "(`reap.core.stats`); `holds` needs both at alpha = 0.05 and at least six scenes where the two differ. "
        f"{REFERENCE_BASELINE} reads neither image nor weights, so its one evaluation is paired with every seed."
    )
    return lines + [""] + md.paragraphs([note])


def make_table(
    eval_paths, out_csv, out_md, out_causes_csv=None, *, envelope: str | os.PathLike | None = None
) -> tuple[list[dict], list[dict]]:
    """Table 6.2 (CSV, Markdown with the cause table under it) and the cause table as CSV.

    ``envelope``: the run's envelope.json, whose tolerances every failure's cause is read
    against; without it the fixed provisional thresholds are used, and the notes say so.
    """
    tables.require_evals(eval_paths, "make_table")
    tolerances = load_tolerances(envelope) if envelope is not None else PROVISIONAL
    rows, cause_rows = summarise(eval_paths, tolerances)
    atomic_write_text(out_csv, tables.csv_text(rows, CSV_COLUMNS, _digits))
    atomic_write_text(out_md, _md(rows, cause_rows, tolerances))
    if out_causes_csv:
        atomic_write_text(out_causes_csv, tables.csv_text(cause_rows, CAUSE_COLUMNS, _digits))
    return rows, cause_rows
