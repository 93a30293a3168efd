"""Chapter 5 outputs: Table 5.1 (success of the eight architectures beside the thesis's
numbers, with parameter counts and inference latency), Fig 5.7 (expert vs agent
trajectory), Fig 5.8 (success per mock-up) and Fig 5.9 (PCA of the decoder-input
embeddings with and without VQ, coloured by episode step).

Inputs are the files evaluation writes (reap.ch5.evaluate): one eval.json per variant and
seed, the agent's trace of trial 0, the expert's trace of the same trial, and the
embedding files.  Nothing here trains or rolls out, so restyling reruns nothing costly.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from reap.core import tables
from reap.core.figures import agent_label, draw_trace_panels, load_npz, load_trace, save_figure
from reap.core.io import atomic_write_text
from reap.core.tables import markdown as md

MOCKUP_IDS = (1, 2, 3, 4, 5)
HELD_OUT = 5

# Thesis Table 5.1: (VQ/VE, action decoder, success mean, std over 3 seeds), in its order.
THESIS_TABLE_5_1 = {
    "VanillaBeT": ("None", "BeT", 0.31, 0.18),
    "ConvBeT": ("None", "BeT", 0.39, 0.19),
    "ConvVQBeT": ("VQ", "BeT", 0.45, 0.17),
    "ConvDP": ("None", "Diffusion", 0.44, 0.19),
    "ConvVQDP": ("VQ", "Diffusion", 0.57, 0.12),
    "ConvDense": ("None", "Dense", 0.61, 0.18),
    "ConvVEDense": ("VE", "Dense", 0.56, 0.12),
    "ConvVQDense": ("VQ", "Dense", 0.90, 0.08),
}
ENCODER_LABEL = {"resnet18_frozen": "ResNet18 (frozen)", "conv_residual": "Conv residual"}
BOTTLENECK_LABEL = {"none": "None", "vq": "VQ", "variational": "VE"}
HEAD_LABEL = {"dense": "Dense", "bet": "BeT", "diffusion": "Diffusion"}

EXPERT_VARIANT = "Expert"  # the rule-based demonstrator's eval.json (reap.ch5.evaluate.evaluate_expert)

CSV_COLUMNS = [
    "variant",
    "encoder",
    "bottleneck",
    "head",
    "seeds",
    "n_seeds",
    "trials_per_seed",
    "trials_total",
    *tables.SUCCESS_COLUMNS,
    "thesis_success_mean",
    "thesis_success_std",
    "difference",
    "success_seen_mean",
    "success_seen_std",
    "success_held_out_mean",
    "success_held_out_std",
    *[f"success_mockup{m}" for m in MOCKUP_IDS],
    "parameters",
    "parameters_trainable",
    "epochs",
    "optimiser_steps",
    "inference_ms_batch1",
    "inference_ms_per_step",
    "num_inference_steps",
    "encoder_pretrained",
]


EVAL_KEYS = ("variant", "seed", "successes", "mockup_ids")


def _load_eval(path) -> dict:
    record = tables.load_eval(path, EVAL_KEYS)
    if len(record["successes"]) != len(record["mockup_ids"]):
        raise ValueError(f"{path}: {len(record['successes'])} successes but {len(record['mockup_ids'])} mock-up ids")
    return record


def _group(eval_paths) -> dict[str, list[dict]]:
    return tables.group_by_variant((_load_eval(path) for path in eval_paths), order=[EXPERT_VARIANT, *THESIS_TABLE_5_1])


def mockup_rates(recs: Sequence[Mapping]) -> dict[int, list[float]]:
    """Per mock-up, each seed's success rate on that mock-up's trials (NaN when it had none)."""
    out = {}
    for m in MOCKUP_IDS:
        out[m] = [
            tables.success_rate([s for s, mid in zip(r["successes"], r["mockup_ids"]) if int(mid) == m]) for r in recs
        ]
    return out


def split_rates(recs: Sequence[Mapping]) -> tuple[list[float], list[float]]:
    """Each seed's success rate on the training mock-ups (1-4) and on the held-out one (5)."""
    seen, held = [], []
    for r in recs:
        pairs = list(zip(r["successes"], r["mockup_ids"]))
        seen.append(tables.success_rate([s for s, mid in pairs if int(mid) != HELD_OUT]))
        held.append(tables.success_rate([s for s, mid in pairs if int(mid) == HELD_OUT]))
    return seen, held


def _label(recs, key: str, labels: dict, fallback: str) -> str:
    tag = (recs[0].get("tags") or {}).get(f"ch5_{key}")
    return labels.get(tag, tag) if tag else fallback


def _one_of(recs, key) -> str:
    """A training figure of every seed (``training.<key>`` of eval.json), ';'-joined when they differ."""
    values = sorted({(r.get("training") or {}).get(key) for r in recs} - {None})
    return ";".join(str(v) for v in values)


def _mean_of(recs, key):
    vals = [float(r[key]) for r in recs if r.get(key) is not None]
    return float(np.mean(vals)) if vals else None


def summarise(eval_paths: Sequence[str | os.PathLike]) -> list[dict]:
    """One row per variant: success over seeds, pooled Wilson interval, thesis value, cost."""
    rows = []
    for variant, recs in _group(eval_paths).items():
        success = tables.success_over_seeds(recs)
        thesis = THESIS_TABLE_5_1.get(variant)
        params = [r.get("parameters", {}).get("total") for r in recs]
        trainable = [r.get("parameters", {}).get("trainable") for r in recs]
        pretrained = sorted({str(r.get("encoder_pretrained", "n/a")) for r in recs})
        steps = sorted({r.get("num_inference_steps") for r in recs if r.get("num_inference_steps") is not None})
        row = {
            "variant": variant,
            "encoder": _label(
                recs, "encoder", ENCODER_LABEL, "ResNet18 (frozen)" if variant == "VanillaBeT" else "Conv residual"
            ),
            "bottleneck": _label(recs, "bottleneck", BOTTLENECK_LABEL, thesis[0] if thesis else ""),
            "head": _label(recs, "head", HEAD_LABEL, thesis[1] if thesis else ""),
            "seeds": success.seeds_text(),
            "n_seeds": len(recs),
            "trials_per_seed": success.trials_span(),
            "trials_total": success.total,
            **success.columns(),
            "thesis_success_mean": thesis[2] if thesis else None,
            "thesis_success_std": thesis[3] if thesis else None,
            "difference": tables.versus_thesis(success.mean, thesis[2] if thesis else None),
            "parameters": params[0] if params and params[0] is not None else None,
            "parameters_trainable": trainable[0] if trainable and trainable[0] is not None else None,
            # what each row's training was given (rows differ: a Dense epoch is cheaper than DP's)
            "epochs": _one_of(recs, "epochs"),
            "optimiser_steps": _one_of(recs, "optimiser_steps"),
            "inference_ms_batch1": _mean_of(recs, "inference_ms_batch1"),
            "inference_ms_per_step": _mean_of(recs, "inference_ms_per_step"),
            "num_inference_steps": ";".join(str(s) for s in steps),
            "encoder_pretrained": ";".join(pretrained),
            "eval_seeds": sorted({int(r["eval_seed"]) for r in recs if r.get("eval_seed") is not None}),
            "threads": sorted({int(r["threads"]) for r in recs if r.get("threads") is not None}),
            # where each seed's policy ran (eval.json's device; None: recorded before it was)
            "devices": sorted({str(r.get("device")) for r in recs if r.get("inference_ms_batch1") is not None}),
            "max_seconds": sorted({float(r["max_seconds"]) for r in recs if r.get("max_seconds") is not None}),
            # (planned, executed) actions per policy call, as the evaluation recorded them
            "horizons": sorted(
                {
                    (int(r["pred_horizon"]), int(r["exec_horizon"]))
                    for r in recs
                    if r.get("pred_horizon") is not None and r.get("exec_horizon") is not None
                }
            ),
        }
        seen, held = split_rates(recs)
        row["success_seen_mean"], row["success_seen_std"] = tables.mean_std(seen)
        row["success_held_out_mean"], row["success_held_out_std"] = tables.mean_std(held)
        for m, rates in mockup_rates(recs).items():
            row[f"success_mockup{m}"] = tables.mean_std(rates)[0]
        if variant == EXPERT_VARIANT:
            row.update(encoder="privileged state", bottleneck="—", head="rule-based")
        rows.append(row)
    return rows


def _pm(mean, std) -> str:
    """'mean ± std' to two decimals (the mean alone for one seed), a dash where there is no mean."""
    return md.plus_minus(mean, std, 2) or md.DASH


def _csv_text(rows: Sequence[Mapping]) -> str:
    return tables.csv_text(rows, CSV_COLUMNS, lambda col: 3 if col.startswith("inference") else 4)


def _unpretrained(row: Mapping) -> bool:
    return "false" in str(row["encoder_pretrained"]).split(";")


def _device_label(device: str) -> str:
    if device == "cpu":
        return "the evaluating machine's CPU"
    if device.startswith("cuda"):
        name = device.removeprefix("cuda").strip(" ()")
        return f"the GPU {name}" if name else "a GPU"
    return "a device the evaluation did not record" if device == "None" else device


def _devices_text(rows: Sequence[Mapping]) -> str:
    """Where the timed policies ran, from their eval.json records; by row when rows differ."""
    devices = sorted({d for r in rows for d in r.get("devices", [])})
    if len(devices) <= 1:
        return _device_label(devices[0]) if devices else "the evaluating machine"
    by_device = {d: [r["variant"] for r in rows if d in r.get("devices", [])] for d in devices}
    return " and ".join(f"{_device_label(d)} ({', '.join(v)})" for d, v in by_device.items())


def _md_text(rows: Sequence[Mapping]) -> str:
    lines = [
        (
            "**Table 5.1** Success rate of the eight architectures in the simulated xArm6 mock-up picking "
            "task (a simulated analogue of the thesis's real-robot experiment), beside the thesis's numbers."
        ),
        "",
        (
            "| Architecture | Encoder | VQ/VE | Action decoder | Success mean ± std | 95% CI | Thesis "
            "| Δ | Mock-ups 1–4 | Mock-up 5 (held out) | Seeds × trials | Parameters | Epochs (steps) "
            "| Inference (ms) |"
        ),
        "|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    any_unpretrained = False
    for r in rows:
        mark = ""
        if _unpretrained(r):
            mark, any_unpretrained = "†", True
        lines.append(
            md.row(
                [
                    f"{r['variant']}{mark}",
                    r["encoder"],
                    r["bottleneck"],
                    r["head"],
                    _pm(r["success_mean"], r["success_std"]),
                    md.interval(r["ci95_low"], r["ci95_high"], 2),
                    _pm(r["thesis_success_mean"], r["thesis_success_std"]),
                    md.signed(r["difference"], 2),
                    _pm(r["success_seen_mean"], r["success_seen_std"]),
                    _pm(r["success_held_out_mean"], r["success_held_out_std"]),
                    f"{r['n_seeds']} × {r['trials_per_seed']}",
                    md.count(r["parameters"]),
                    f"{r['epochs']} ({r['optimiser_steps']})" if r.get("epochs") else md.DASH,
                    md.number(r["inference_ms_batch1"], 1),
                ]
            )
        )
    eval_seeds = sorted({s for r in rows for s in r["eval_seeds"]})
    threads = sorted({t for r in rows for t in r["threads"]})
    dp_steps = sorted({s for r in rows for s in str(r["num_inference_steps"]).split(";") if s})
    limits = sorted({t for r in rows for t in r.get("max_seconds", [])})
    within = f" within {' or '.join(f'{t:g}' for t in limits)} s" if limits else ""
    chunks = sorted({h for r in rows if r["num_inference_steps"] for h in r.get("horizons", []) if h[0] > h[1]})
    chunking = "".join(f"; a Diffusion Policy call plans {p} actions and {e} are executed" for p, e in chunks)
    notes = [
        (
            "Success: mean ± sample standard deviation (ddof = 1) over training seeds of each seed's "
            f"success rate (success = gripper above 260 mm holding the mock-up{within}, 30 s in the thesis; trials are "
            "spread evenly over the five mock-ups, 10 each of 50 in the thesis, and mock-up 5 is held out "
            "of the training data). 95% CI: Wilson score interval over all trials of all seeds pooled (it "
            "ignores the spread between seeds). Thesis: Table 5.1, mean ± std over 3 seeds of 50 "
            "real-robot trials. Δ: reproduced mean − thesis mean."
        ),
        "Parameters: every parameter of the policy (encoder, bottleneck, head; a frozen encoder "
        "included). Epochs (steps): the training each row was given, in passes over the training "
        "windows and optimiser steps; rows differ because an epoch of BeT (3 frames a window) or "
        "Diffusion Policy (2 frames and a U-Net) costs several Dense epochs on a CPU. Inference: median "
        "wall time of one batch-1 policy call on "
        + _devices_text(rows)
        + (f" with {', '.join(map(str, threads))} torch thread(s)" if threads else "")
        + chunking
        + (f", with {', '.join(dp_steps)} denoising step(s)" if dp_steps else "")
        + ". Thesis: ~2 ms for ConvVQDense on a laptop GPU, > 300 ms for DP.",
    ]
    if len(eval_seeds) == 1:
        notes.append(
            f"Every variant and seed is rolled out on the same trials (evaluation seed {eval_seeds[0]}), "
            "so the comparisons are paired."
        )
    elif eval_seeds:
        notes.append(f"Evaluation seeds differ between rows ({eval_seeds}): comparisons are not paired.")
    if any(r["variant"] == EXPERT_VARIANT for r in rows):
        notes.append(
            "Expert: the rule-based demonstrator that recorded the training data, on the same "
            "trials; it reads the mock-up's pose (privileged state) and runs at the 30 Hz "
            "recording rate, where the policies act at 3 Hz."
        )
    if any_unpretrained:
        notes.append(
            "† The frozen ResNet18 encoder ran with randomly initialised weights: no local "
            "ImageNet weights file was given and none is downloaded, whereas the thesis (after "
            "Shafiullah et al.) used pretrained weights."
        )
    return "\n".join(lines + [""] + md.paragraphs(notes))


def make_table(eval_paths: Sequence[str | os.PathLike], out_csv, out_md) -> list[dict]:
    """Table 5.1 from per-seed eval.json files, as CSV and Markdown (each written atomically)."""
    tables.require_evals(eval_paths, "make_table")
    rows = summarise(eval_paths)
    atomic_write_text(out_csv, _csv_text(rows))
    atomic_write_text(out_md, _md_text(rows))
    return rows


# --------------------------------------------------------------------------------------
# Figures
# --------------------------------------------------------------------------------------


def make_mockup_figure(eval_paths: Sequence[str | os.PathLike], out_png, out_pdf) -> dict:
    """Fig 5.8: grouped bars, one group per variant, one bar per mock-up; error bars = std over seeds.

    Returns {variant: {mock-up: (mean, std)}} as plotted.
    """
    from matplotlib.figure import Figure

    grouped = _group(eval_paths)
    if not grouped:
        raise ValueError("make_mockup_figure: no eval.json files given")
    stats = {v: {m: tables.mean_std(r) for m, r in mockup_rates(recs).items()} for v, recs in grouped.items()}
    n_seeds = sorted({len(recs) for recs in grouped.values()})
    variants = list(stats)
    width = 0.8 / len(MOCKUP_IDS)
    colours = ["#4c72b0", "#55a868", "#c44e52", "#8172b2", "#ccb974"]
    fig = Figure(figsize=(max(7.0, 1.1 * len(variants) + 2), 4.2), layout="constrained")
    ax = fig.subplots()
    x = np.arange(len(variants))
    for j, m in enumerate(MOCKUP_IDS):
        means = np.array([stats[v][m][0] for v in variants])
        stds = np.array([stats[v][m][1] for v in variants])
        label = f"mock-up {m}" + (" (held out)" if m == HELD_OUT else "")
        ax.bar(
            x + (j - (len(MOCKUP_IDS) - 1) / 2) * width,
            np.nan_to_num(means),
            width * 0.95,
            yerr=np.where(np.isnan(stds), 0.0, stds),
            capsize=2,
            color=colours[j % len(colours)],
            hatch="//" if m == HELD_OUT else None,
            edgecolor="black",
            linewidth=0.4,
            label=label,
            error_kw={"elinewidth": 0.8},
        )
    ax.set_xticks(x, variants, rotation=25, ha="right")
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("success rate")
    ax.set_xlabel("architecture")
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(ncols=5, fontsize="small", loc="upper center", bbox_to_anchor=(0.5, -0.32), frameon=False)
    seeds = "/".join(map(str, n_seeds))
    ax.set_title(f"Fig 5.8: success per mock-up (mean ± std over {seeds} seed(s))")
    save_figure(fig, out_png, out_pdf)
    return stats


def pca_2d(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First two principal components of rows of ``x`` and their explained-variance ratios.

    Signs are fixed (largest-magnitude loading positive) so the picture does not flip
    between runs of the same data.
    """
    x = np.asarray(x, np.float64)
    if x.ndim != 2 or x.shape[0] < 2:
        return np.zeros((x.shape[0] if x.ndim else 0, 2)), np.zeros(2)
    xc = x - x.mean(axis=0)
    u, s, vt = np.linalg.svd(xc, full_matrices=False)
    k = min(2, vt.shape[0])
    flip = np.sign(vt[np.arange(k), np.abs(vt[:k]).argmax(axis=1)])
    flip[flip == 0] = 1.0
    proj = np.zeros((x.shape[0], 2))
    proj[:, :k] = xc @ (vt[:k].T * flip)
    var = s**2
    ratio = np.zeros(2)
    ratio[:k] = var[:k] / var.sum() if var.sum() > 0 else 0.0
    return proj, ratio


def make_embedding_figure(
    vq_embeddings,
    plain_embeddings,
    out_png,
    out_pdf,
    *,
    labels: tuple[str, str] = ("ConvVQDense (with VQ)", "ConvDense (without VQ)"),
) -> dict:
    """Fig 5.9: PCA of the embeddings the action decoder reads, with VQ (top) and without (bottom).

    Each input is an embeddings .npz from evaluation (embeddings (T, D), step (T,)[, trial]).
    Points are coloured by episode step; consecutive steps of a trial are joined faintly.
    Returns the explained-variance ratios per panel.
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.0, 8.0), layout="constrained")
    axes = fig.subplots(2, 1)
    out = {}
    data = [load_npz(p) if isinstance(p, (str, os.PathLike)) else dict(p) for p in (vq_embeddings, plain_embeddings)]
    vmax = max([int(np.max(d["step"])) for d in data if len(d.get("step", []))] or [1])
    scatter = None
    for ax, d, label in zip(axes, data, labels):
        emb, step = np.asarray(d.get("embeddings", np.zeros((0, 0)))), np.asarray(d.get("step", np.zeros(0)))
        if emb.ndim != 2 or emb.shape[0] < 2:
            ax.text(0.5, 0.5, "no embeddings recorded", ha="center", va="center", transform=ax.transAxes)
            ax.set_title(label)
            out[label] = [0.0, 0.0]
            continue
        proj, ratio = pca_2d(emb)
        trial = np.asarray(d.get("trial", np.zeros(len(step), int)))
        for t in np.unique(trial):
            sel = trial == t
            ax.plot(proj[sel, 0], proj[sel, 1], color="0.7", lw=0.6, zorder=1)
        scatter = ax.scatter(
            proj[:, 0], proj[:, 1], c=step, cmap="viridis", vmin=0, vmax=vmax, s=18, edgecolors="none", zorder=2
        )
        ax.set_xlabel(f"PC 1 ({100 * ratio[0]:.0f}% of variance)")
        ax.set_ylabel(f"PC 2 ({100 * ratio[1]:.0f}% of variance)")
        ax.set_title(f"{label}: {emb.shape[0]} frames, {emb.shape[1]}-D")
        ax.grid(True, alpha=0.3)
        out[label] = ratio.tolist()
    if scatter is not None:
        fig.colorbar(scatter, ax=list(axes), label="episode step (3 Hz)", shrink=0.8)
    fig.suptitle("Fig 5.9: decoder-input embeddings, first two principal components")
    save_figure(fig, out_png, out_pdf)
    return out


AGENT_COLOUR = "#5fb4e6"  # sky blue, as in the thesis
TRACE_PANELS = (
    ("x", "x [mm]", 1000.0),
    ("y", "y [mm]", 1000.0),
    ("z", "z [mm]", 1000.0),
    ("yaw", "yaw [deg]", 180.0 / math.pi),
    ("close", "gripper closed", 1.0),
)
TRACE_KEYS = ("t",) + tuple(k for k, _, _ in TRACE_PANELS)


def make_trajectory_figure(agent_trace, expert_trace, out_png, out_pdf, *, title: str | None = None) -> None:
    """Fig 5.7: x, y, z, yaw and the close state over time, expert (orange) and agent (sky blue).

    Traces are .npz paths (or mappings) with t [s], x, y, z [m], yaw [rad], close (0/1),
    recorded on the same evaluation trial (the expert at 30 Hz, the agent at 3 Hz).
    """
    from matplotlib.figure import Figure

    agent, expert = load_trace(agent_trace, TRACE_KEYS), load_trace(expert_trace, TRACE_KEYS)
    fig = Figure(figsize=(6.4, 8.4), layout="constrained")
    axes = draw_trace_panels(
        fig,
        TRACE_PANELS,
        expert,
        agent,
        agent_colour=AGENT_COLOUR,
        agent_name=agent_label(agent_trace),
        step_keys=("close",),
    )
    axes[-1].set_yticks([0, 1], ["open", "closed"])
    mock = agent.get("mockup_id")
    outcome = ""
    if "success" in agent and "success" in expert:
        outcome = (
            f"\nexpert {'succeeded' if bool(expert['success']) else 'failed'}, "
            f"agent {'succeeded' if bool(agent['success']) else 'failed'}"
        )
    fig.suptitle(
        title
        or "Fig 5.7: expert vs trained agent on evaluation trial 0"
        + (f" (mock-up {int(mock)})" if mock is not None else "")
        + outcome,
        fontsize=10,
    )
    save_figure(fig, out_png, out_pdf)


FIGURE_NAMES = ("fig_5_7", "fig_5_8", "fig_5_9")


def make_figures(
    eval_paths,
    agent_trace,
    expert_trace,
    vq_embeddings,
    plain_embeddings,
    out_dir,
    *,
    labels: tuple[str, str] | None = None,
) -> list[str]:
    """Figs 5.7-5.9 as ``out_dir``/fig_5_{7,8,9}.{png,pdf}; returns the paths written."""
    out_dir = Path(out_dir)
    paths = {name: (out_dir / f"{name}.png", out_dir / f"{name}.pdf") for name in FIGURE_NAMES}
    make_trajectory_figure(agent_trace, expert_trace, *paths["fig_5_7"])
    make_mockup_figure(eval_paths, *paths["fig_5_8"])
    kw = {"labels": labels} if labels else {}
    make_embedding_figure(vq_embeddings, plain_embeddings, *paths["fig_5_9"], **kw)
    return [str(p) for pair in paths.values() for p in pair]
