"""Chapter 6 outputs: Table 6.2 (success of yolo-vs, cnn-c2f, vq-norec, vq-rec beside the
thesis's numbers), the failure-cause breakdown (x-y vs z), Fig 6.8 (offline predictions on
the expert demonstration), Fig 6.9 (expert vs agent rollout from the same start) and
Fig 6.10 (t-SNE of the embeddings the target-position decoder reads).

Inputs are the files reap.ch6.evaluate writes: one eval.json per approach and seed, and
per approach its trace.npz, offline.npz and embeddings.npz.  Nothing here trains or
rolls out.  The failure causes are counted after every record is relabelled against the
grasp envelope measured in the same run (envelope.json, ``reap.ch6.causes``).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from reap.ch6.causes import CAUSES, PROVISIONAL, FailureTolerances, load_tolerances, relabel_causes
from reap.core.figures import EXPERT_COLOUR, load_npz, save_figure
from reap.core.io import atomic_write_text
from reap.core.stats import wilson_interval
from reap.core.tables import csv_text, format_number, group_by_variant, load_eval, mean_std

AGENT_COLOUR = "#5fb4e6"  # sky blue, as in chapter 5's figures

CLUSTER_SIZES = (2, 3, 4, 5)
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

CSV_COLUMNS = [
    "approach",
    "vq",
    "reconstruction",
    "seeds",
    "n_seeds",
    "trials_per_seed",
    "trials_total",
    "success_mean",
    "success_std",
    "ci95_low",
    "ci95_high",
    "thesis_success",
    "difference",
    *[f"success_n{n}" for n in CLUSTER_SIZES],
    "failures",
    *[f"failures_{c}" for c in CAUSES],
    "mean_abs_z_error_mm",
    "mean_xy_error_mm",
    "parameters",
    "inference_ms_batch1",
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
    return group_by_variant(
        (load_eval(path, EVAL_KEYS) for path in eval_paths), order=list(THESIS_TABLE_6_2), what="approach"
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


def summarise(
    eval_paths: Sequence[str | os.PathLike], tolerances: FailureTolerances = PROVISIONAL
) -> tuple[list[dict], list[dict]]:
    """(Table 6.2 rows, failure-cause rows), one per approach, every failure's cause read
    against ``tolerances`` (the run's grasp envelope; `PROVISIONAL` where there is none)."""
    rows, cause_rows = [], []
    limits = tolerances.as_record()
    for variant, recs in _group(eval_paths).items():
        recs = [relabel_causes(r, tolerances) for r in recs]
        per_seed = [float(np.mean(r["successes"])) for r in recs]  # load_eval refuses a seed without trials
        trials = [len(r["successes"]) for r in recs]
        k, n = int(sum(sum(r["successes"]) for r in recs)), int(sum(trials))
        low, high = wilson_interval(k, n)
        mean, std = mean_std(per_seed)
        thesis = THESIS_TABLE_6_2.get(variant)
        all_trials = _trials(recs)
        failed = [t for t in all_trials if not t["success"]]
        counts = {c: sum(1 for t in failed if t["cause"] == c) for c in CAUSES}
        row = {
            "approach": variant,
            "vq": _model_flag(recs, "vq"),
            "reconstruction": _model_flag(recs, "reconstruction"),
            "seeds": ";".join(str(int(r["seed"])) for r in recs),
            "n_seeds": len(recs),
            "trials_per_seed": str(trials[0]) if len(set(trials)) == 1 else f"{min(trials)}-{max(trials)}",
            "trials_total": n,
            "success_mean": mean,
            "success_std": std,
            "ci95_low": low,
            "ci95_high": high,
            "thesis_success": thesis[2] if thesis else None,
            "difference": (mean - thesis[2]) if thesis and not math.isnan(mean) else None,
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


def _digits(col: str) -> int:
    return 2 if col.endswith("_mm") or col.startswith("inference") else 4


def _num(v, d=2) -> str:
    return format_number(v, d)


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
    dash = "—"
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
        std = _num(r["success_std"])
        success = f"{_num(r['success_mean'])} ± {std}" if std else _num(r["success_mean"])
        lines.append(
            "| "
            + " | ".join(
                [
                    r["approach"],
                    r["vq"] or dash,
                    r["reconstruction"] or dash,
                    success,
                    f"{_num(r['ci95_low'])}–{_num(r['ci95_high'])}",
                    _num(r["thesis_success"]) if r["thesis_success"] is not None else dash,
                    f"{r['difference']:+.2f}" if r["difference"] is not None else dash,
                    f"{r['n_seeds']} × {r['trials_per_seed']}",
                    f"{r['failures_xy']} / {r['failures_z']} / {r['failures_other']}",
                    f"{int(r['parameters']):,}" if r["parameters"] is not None else dash,
                    _num(r["inference_ms_batch1"], 1) or dash,
                ]
            )
            + " |"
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
    lines += [""] + [p for n in notes for p in (n, "")]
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
            "| "
            + " | ".join(
                [
                    c["approach"],
                    str(c["trials_total"]),
                    str(c["failures"]),
                    str(c["failures_xy"]),
                    str(c["failures_z"]),
                    str(c["failures_other"]),
                    _num(c["share_z"]) or dash,
                    _num(c["failed_mean_abs_z_error_mm"], 1) or dash,
                    f"{c['failed_too_high']} / {c['failed_too_low']}",
                ]
            )
            + " |"
        )
    return "\n".join(lines) + "\n"


def make_table(
    eval_paths, out_csv, out_md, out_causes_csv=None, *, envelope: str | os.PathLike | None = None
) -> tuple[list[dict], list[dict]]:
    """Table 6.2 (CSV, Markdown with the cause table under it) and the cause table as CSV.

    ``envelope``: the run's envelope.json, whose tolerances every failure's cause is read
    against; without it the fixed provisional thresholds are used, and the notes say so.
    """
    if not eval_paths:
        raise ValueError("make_table: no eval.json files given")
    tolerances = load_tolerances(envelope) if envelope is not None else PROVISIONAL
    rows, cause_rows = summarise(eval_paths, tolerances)
    atomic_write_text(out_csv, csv_text(rows, CSV_COLUMNS, _digits))
    atomic_write_text(out_md, _md(rows, cause_rows, tolerances))
    if out_causes_csv:
        atomic_write_text(out_causes_csv, csv_text(cause_rows, CAUSE_COLUMNS, _digits))
    return rows, cause_rows


# --------------------------------------------------------------------------------------
# Figures
# --------------------------------------------------------------------------------------
VARIANT_COLOURS = {"yolo-vs": "#8172b2", "cnn-c2f": "#c44e52", "vq-norec": "#55a868", "vq-rec": AGENT_COLOUR}
AXES = (("x", 0), ("y", 1), ("z", 2))


def _variant(data: Mapping, fallback: str) -> str:
    v = data.get("variant")
    return str(v) if v is not None and np.asarray(v).ndim == 0 else fallback


def make_offline_figure(offline: Mapping[str, str | os.PathLike], out_png, out_pdf) -> dict:
    """Fig 6.8: each model's offline prediction of the target position on the expert demo, x/y/z.

    `offline` maps approach -> offline.npz.  Only the servoing part is drawn (the
    predictions steer nothing after it).  Returns the servo-phase RMS error (mm) per approach.
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 7.5), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    errors, truth = {}, None
    for name, path in offline.items():
        d = load_npz(path)
        n = int(d["servo_steps"]) if int(d["servo_steps"]) > 0 else len(d["t"])
        t, pred = d["t"][:n], d["prediction"][:n] * 1e3
        truth = (t, d["target_rel"][:n] * 1e3)
        errors[name] = float(np.sqrt(np.mean(np.sum((pred - truth[1]) ** 2, axis=1)))) if n else math.nan
        for ax, (_label, i) in zip(axes, AXES):
            ax.plot(
                t,
                pred[:, i],
                color=VARIANT_COLOURS.get(name),
                lw=1.5,
                label=f"{name} (RMS error {errors[name]:.1f} mm)",
            )
    if truth is not None:
        for ax, (label, i) in zip(axes, AXES):
            ax.plot(truth[0], truth[1][:, i], color="black", lw=1.2, ls="--", label="ground truth")
            ax.set_ylabel(f"target {label} rel. gripper [mm]")
            ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize="small", frameon=False)
    axes[-1].set_xlabel("time along the expert demonstration [s]")
    fig.suptitle("Fig 6.8: offline target-position predictions on the expert demonstration's frames")
    save_figure(fig, out_png, out_pdf)
    return errors


def make_rollout_figure(trace, out_png, out_pdf, *, agent: str = "vq-rec") -> dict:
    """Fig 6.9: gripper x, y, z and twist over time, expert (orange) vs agent (sky blue), same start."""
    from matplotlib.figure import Figure

    d = load_npz(trace) if isinstance(trace, (str, os.PathLike)) else dict(trace)
    agent_t = np.concatenate([d["t"], d["replay_t"]])
    agent_xyz = np.concatenate([d["tcp"], np.stack([d["replay_x"], d["replay_y"], d["replay_z"]], 1)])
    agent_yaw = np.concatenate([d["yaw"], d["replay_yaw"]])
    fig = Figure(figsize=(6.4, 7.6), layout="constrained")
    axes = fig.subplots(4, 1, sharex=True)
    panels = [(f"{k} [mm]", d["expert_tcp"][:, i] * 1e3, agent_xyz[:, i] * 1e3) for k, i in AXES]
    panels.append(("twist [deg]", np.degrees(d["expert_yaw"]), np.degrees(agent_yaw)))
    for ax, (label, expert, agent_v) in zip(axes, panels):
        ax.plot(d["expert_t"][: len(expert)], expert, color=EXPERT_COLOUR, lw=1.8, label="expert")
        ax.plot(agent_t[: len(agent_v)], agent_v, color=AGENT_COLOUR, lw=1.8, label=f"agent ({agent})")
        ax.axvline(d["t"][-1], color="0.6", lw=0.8, ls=":")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize="small", frameon=False)
    axes[-1].set_xlabel("time [s] (dotted: the agent's servoing ends, the replayed grasp-twist-lift starts)")
    outcome = (
        f"expert {'succeeded' if bool(d['expert_success']) else 'failed'}, agent "
        f"{'succeeded' if bool(d['success']) else 'failed'}"
    )
    fig.suptitle(f"Fig 6.9: expert vs trained agent from the same start ({outcome})", fontsize=10)
    save_figure(fig, out_png, out_pdf)
    return {"success": bool(d["success"]), "expert_success": bool(d["expert_success"])}


def tsne_2d(x: np.ndarray, perplexity: float = 5.0, random_state: int = 0) -> np.ndarray:
    """sklearn's t-SNE of rows of x (perplexity capped below the sample count)."""
    from sklearn.manifold import TSNE

    x = np.asarray(x, np.float64)
    if x.shape[0] < 3:
        return np.zeros((x.shape[0], 2))
    p = min(float(perplexity), (x.shape[0] - 1) / 3.0)
    return TSNE(n_components=2, perplexity=p, random_state=random_state, init="pca").fit_transform(x)


def make_embedding_figure(
    embeddings: Mapping[str, str | os.PathLike], out_png, out_pdf, *, perplexity: float = 5.0, random_state: int = 0
) -> dict:
    """Fig 6.10: t-SNE (perplexity 5) of each IL model's embeddings of the expert demo, coloured by step."""
    from matplotlib.figure import Figure

    names = list(embeddings)
    fig = Figure(figsize=(4.2 * max(1, len(names)), 4.4), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, max(1, len(names))))
    out, scatter = {}, None
    for ax, name in zip(axes, names):
        d = load_npz(embeddings[name])
        emb, step = d["embeddings"], d["step"]
        if emb.ndim != 2 or emb.shape[0] < 3:
            ax.text(0.5, 0.5, "no embeddings", ha="center", va="center", transform=ax.transAxes)
            ax.set_title(name)
            continue
        xy = tsne_2d(emb, perplexity, random_state)
        ax.plot(xy[:, 0], xy[:, 1], color="0.75", lw=0.6, zorder=1)
        scatter = ax.scatter(xy[:, 0], xy[:, 1], c=step, cmap="viridis", s=16, edgecolors="none", zorder=2)
        gaps = np.linalg.norm(np.diff(xy, axis=0), axis=1)
        out[name] = {
            "frames": int(emb.shape[0]),
            "dim": int(emb.shape[1]),
            "mean_step_gap_over_spread": float(gaps.mean() / (xy.std() + 1e-12)),
        }
        ax.set_title(f"{name}: {emb.shape[0]} frames, {emb.shape[1]}-D")
        ax.set_xlabel("t-SNE 1")
        ax.set_ylabel("t-SNE 2")
    if scatter is not None:
        fig.colorbar(scatter, ax=list(axes), label="step of the expert demonstration (15 Hz)", shrink=0.85)
    fig.suptitle(f"Fig 6.10: t-SNE (perplexity {perplexity:g}) of the embeddings the target-position decoder reads")
    save_figure(fig, out_png, out_pdf)
    return out


FIGURE_NAMES = ("fig_6_8", "fig_6_9", "fig_6_10")


def _by_variant(paths) -> dict[str, str]:
    """approach -> file, the approach read from the file (embeddings) or its path (offline)."""
    out = {}
    for p in paths:
        name = None
        with np.load(p) as npz:
            if "variant" in npz.files:
                name = str(npz["variant"])
        if name is None:
            name = next((v for v in sorted(THESIS_TABLE_6_2, key=len, reverse=True) if v in str(p)), Path(p).stem)
        out.setdefault(name, str(p))
    order = list(THESIS_TABLE_6_2)
    return dict(sorted(out.items(), key=lambda kv: order.index(kv[0]) if kv[0] in order else len(order)))


def make_figures(offline_paths, agent_trace, embedding_paths, out_dir, *, agent: str = "vq-rec") -> list[str]:
    """Figs 6.8-6.10 as out_dir/fig_6_{8,9,10}.{png,pdf}.

    offline_paths / embedding_paths: one file per IL approach (the approach is read from
    the embeddings file, and from the path for offline files); yolo-vs is left out of
    both, as in the thesis.
    """
    out_dir = Path(out_dir)
    paths = {n: (out_dir / f"{n}.png", out_dir / f"{n}.pdf") for n in FIGURE_NAMES}
    offline = {k: v for k, v in _by_variant(offline_paths).items() if k != "yolo-vs"}
    embeddings = {k: v for k, v in _by_variant(embedding_paths).items() if k != "yolo-vs"}
    make_offline_figure(offline, *paths["fig_6_8"])
    make_rollout_figure(agent_trace, *paths["fig_6_9"], agent=agent)
    make_embedding_figure(embeddings, *paths["fig_6_10"])
    return [str(p) for pair in paths.values() for p in pair]
