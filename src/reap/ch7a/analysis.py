"""Chapter 7a outputs: Table 7.1 and the slot figures (Figs 7.6-7.9).

Table 7.1: each pipeline's success rate on each task, mean ± std over training seeds
beside the thesis's, a Wilson interval over all episodes, and each RepL pipeline paired
with its ResNet18 twin on the shared episodes (both were rolled out from the same initial
states): the sign-flip test over episodes and the crossed seed x episode bootstrap interval
of ``reap.core.stats``, with McNemar's counts of the episodes only one of them solved.

Figs 7.6-7.8: for one timestep of one task, the three highest-scoring patches of each of
the four slots on both cameras; Fig 7.9: one slot's top patches across an episode of
Square on the eye-in-hand camera.  "Score" is the slot's share of the MESH transport
plan over the patches: what the slot's embedding is the weighted mean of.

Inputs are what evaluation writes (``reap.ch7a.evaluate``); nothing here rolls out.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence

import numpy as np

from reap.ch7a.source import describe as describe_source
from reap.core import tables
from reap.core.figures import save_figure
from reap.core.io import atomic_write_text
from reap.core.nn.windows import evenly_spaced
from reap.core.slots import draw_patches, slot_colour, top_patches
from reap.core.tables import markdown as md

# Thesis Table 7.1 (success over 50 rollouts; robomimic's proficient-human data).
THESIS_TABLE_7_1 = {
    "BeT": {"lift": 1.00, "can": 0.88, "square": 0.62},
    "ModifiedBeT": {"lift": 0.94, "can": 0.82, "square": 0.58},
    "DP": {"lift": 1.00, "can": 0.98, "square": 0.90},
    "ModifiedDP": {"lift": 0.98, "can": 0.98, "square": 0.86},
}
TWINS = {"ModifiedBeT": "BeT", "ModifiedDP": "DP"}  # RepL pipeline -> the ResNet18 pipeline it modifies
TASK_LABEL = {"lift": "Lift", "can": "Can", "square": "Square"}
CAMERA_LABEL = {"agentview_image": "agentview", "robot0_eye_in_hand_image": "eye-in-hand"}
EVAL_KEYS = ("task", "pipeline", "seed", "successes", "episode_seed", "initial_state_sha256")

CSV_COLUMNS = [
    "task",
    "pipeline",
    "n_seeds",
    "episodes_per_seed",
    *tables.SUCCESS_COLUMNS,
    "thesis_success",
    "difference",
    "twin",
    "twin_difference",
    "twin_difference_ci_low",
    "twin_difference_ci_high",
    "mcnemar_only_this",
    "mcnemar_only_twin",
    "paired_p",
    "inference_ms_mean",
]


def _check_shared_episodes(groups: Mapping) -> None:
    """Every pipeline and seed of a task must have started from the same initial states (on the
    episodes all of them ran, where some ran more evaluation rounds)."""
    for task in {t for t, _ in groups}:
        starts = {
            (p, s): tuple(r["initial_state_sha256"]) for (t, p), seeds in groups.items() if t == task
            for s, r in seeds.items()
        }  # fmt: skip
        if not tables.agree_on_shared_prefix(starts.values()):
            raise ValueError(f"{task}: the evaluations did not start from the same initial states: {sorted(starts)}")


def _source_key(record: Mapping | None) -> str | None:
    return json.dumps(record, sort_keys=True) if record else None


def _check_one_source(groups: Mapping) -> None:
    """Every pipeline and seed of a task must have learnt from the same demonstrations (eval.json's
    ``data_source``): rows of one task on different data would compare datasets, not pipelines."""
    for task in sorted({t for t, _ in groups}):
        sources: dict[str | None, list[str]] = {}
        for (t, p), seeds in sorted(groups.items()):
            for s, r in sorted(seeds.items()) if t == task else ():
                sources.setdefault(_source_key(r.get("data_source")), []).append(f"{p} seed {s}")
        if len(sources) > 1:
            mixed = "; ".join(
                f"{', '.join(runs)}: {describe_source(json.loads(k) if k else None)}" for k, runs in sources.items()
            )
            raise ValueError(f"{task}: the evaluations come from different demonstrations ({mixed})")


def _order(groups: Mapping, tasks: Sequence[str]) -> list[tuple[str, str]]:
    pipelines = list(THESIS_TABLE_7_1) + sorted({p for _, p in groups} - set(THESIS_TABLE_7_1))
    task_order = list(tasks) + sorted({t for t, _ in groups} - set(tasks))
    return [(t, p) for t in task_order for p in pipelines if (t, p) in groups]


def summarise(eval_paths: Sequence[str | os.PathLike], tasks: Sequence[str] = tuple(TASK_LABEL)) -> list[dict]:
    groups = tables.group_by_seed((tables.load_eval(path, EVAL_KEYS) for path in eval_paths), ("task", "pipeline"))
    _check_shared_episodes(groups)
    _check_one_source(groups)
    rows = []
    for task, pipeline in _order(groups, tasks):
        seeds = groups[(task, pipeline)]
        success = tables.success_over_seeds(seeds.values())
        thesis = THESIS_TABLE_7_1.get(pipeline, {}).get(task)
        latency = [r["inference_ms_mean"] for r in seeds.values() if r.get("inference_ms_mean") is not None]
        row = {
            "task": task,
            "pipeline": pipeline,
            "n_seeds": len(seeds),
            "episodes_per_seed": success.trials_listed(),
            **success.columns(),
            "thesis_success": thesis,
            "difference": tables.versus_thesis(success.mean, thesis),
            "inference_ms_mean": float(np.mean(latency)) if latency else None,
            "data_source": next(iter(seeds.values())).get("data_source"),  # one per task (_check_one_source)
            "twin": TWINS.get(pipeline, ""),
            "twin_difference": None,
            "twin_difference_ci_low": None,
            "twin_difference_ci_high": None,
            "mcnemar_only_this": None,
            "mcnemar_only_twin": None,
            "paired_p": None,
        }
        twin = groups.get((task, row["twin"]))
        if twin:
            pair = tables.paired_cells(seeds.values(), twin.values())
            row.update(
                twin_difference=pair["difference"],
                twin_difference_ci_low=pair["ci_low"],
                twin_difference_ci_high=pair["ci_high"],
                mcnemar_only_this=pair["only_a"],
                mcnemar_only_twin=pair["only_b"],
                paired_p=pair["p_value"],
            )
        rows.append(row)
    return rows


def _data_text(rows: Sequence[Mapping]) -> str:
    """The footnote's sentence on what the reproduced rows learnt from, per task (eval.json's
    ``data_source``); it says so when the tasks' data differ in kind."""
    by_task = {r["task"]: r.get("data_source") for r in rows}
    texts = {t: describe_source(src) for t, src in by_task.items()}
    if len(set(texts.values())) == 1:
        return f"Reproduced rows' data: {next(iter(texts.values()))}."
    kinds = {(src or {}).get("kind") for src in by_task.values()}
    per_task = "; ".join(f"{TASK_LABEL.get(t, t)}, {text}" for t, text in texts.items())
    mixed = " The tasks' data are of different kinds, so their rows are not alike." if len(kinds) > 1 else ""
    return f"Reproduced rows' data: {per_task}.{mixed}"


def _md_text(rows: Sequence[Mapping]) -> str:
    tasks = list(dict.fromkeys(r["task"] for r in rows))
    pipelines = list(dict.fromkeys(r["pipeline"] for r in rows))
    by = {(r["task"], r["pipeline"]): r for r in rows}
    head = " | ".join(f"{TASK_LABEL.get(t, t)} (reproduced) | {TASK_LABEL.get(t, t)} (thesis)" for t in tasks)
    lines = [
        (
            "**Table 7.1** Success rates of the original (ResNet18 encoder) and modified (RepL module) "
            "BeT and Diffusion Policy pipelines on robomimic's Lift, Can and Square in robosuite, beside the thesis's."
        ),
        "",
        f"| Pipeline | {head} |",
        "|---|" + "---:|---:|" * len(tasks),
    ]
    for p in pipelines:
        cells = []
        for t in tasks:
            r = by.get((t, p))
            cell = (
                md.success_percent(r["success_mean"], r["success_std"], r["ci95_low"], r["ci95_high"]) if r else md.DASH
            )
            cells += [cell, md.percent(THESIS_TABLE_7_1.get(p, {}).get(t))]
        lines.append(md.row([p, *cells]))
    lines += ["", "**RepL against the encoder it replaces**, on the same episodes:", ""]
    lines += md.pairs_head("Task", "Only RepL / only ResNet18 succeeded")
    lines += [
        md.pair_row(
            TASK_LABEL.get(r["task"], r["task"]), f"{r['pipeline']} − {r['twin']}", r["twin_difference"],
            r["twin_difference_ci_low"], r["twin_difference_ci_high"], r["mcnemar_only_this"], r["mcnemar_only_twin"],
            r["paired_p"],
        )
        for r in rows
        if r["twin_difference"] is not None
    ]  # fmt: skip
    seeds, episodes = md.seeds_and_trials(rows, "episodes_per_seed")
    lines += [
        "",
        (
            f"Reproduced: mean ± sample standard deviation (ddof = 1) over {seeds} training "
            f"seed(s) of each seed's success rate over {episodes} rollouts; in brackets the Wilson 95% "
            "interval over all rollouts of all seeds pooled. A rollout succeeds when the task's own success check "
            "holds within the horizon. Thesis: Table 7.1 (50 rollouts, robomimic's proficient-human data). "
            + _data_text(rows)
        ),
        "",
        (
            "Every pipeline and seed of a task starts its rollouts from the same seeded initial states (checked "
            "by their state hashes), so a RepL pipeline and its ResNet18 twin pair up episode by episode: "
            "the sign-flip test over episodes (each episode's mean over seeds of the paired difference; an "
            "episode's start is shared by every seed, so it is the unit), and the interval resamples seeds and "
            "episodes as crossed factors (Owen's pigeonhole bootstrap). The counts are the (seed, episode) pairs "
            "only one of the two solved."
        ),
        "",
    ]
    return "\n".join(lines)


def make_table(eval_paths: Sequence[str | os.PathLike], out_csv, out_md, tasks: Sequence[str] = tuple(TASK_LABEL)):
    """Table 7.1 from per-seed eval.json files, as CSV and Markdown (each written atomically)."""
    tables.require_evals(eval_paths, "make_table")
    rows = summarise(eval_paths, tasks)
    atomic_write_text(out_csv, tables.csv_text(rows, CSV_COLUMNS, lambda col: 2 if col.startswith("inference") else 4))
    atomic_write_text(out_md, _md_text(rows))
    return rows


# --------------------------------------------------------------------------------------
# Slot figures
# --------------------------------------------------------------------------------------


def load_slot_trace(path: str | os.PathLike) -> dict:
    """An evaluation trace with the plans of a RepL pipeline; a clear error for a ResNet18 one."""
    with np.load(path) as data:
        trace = {k: data[k] for k in data.files}
    if not any(k.startswith("plan_") for k in trace):
        raise ValueError(f"{path}: no slot plans (the figure needs a RepL pipeline's evaluation trace)")
    return trace


def make_slot_figure(trace_path, out_png, out_pdf, *, task: str, step: int | None = None, top_k: int = 3) -> dict:
    """Figs 7.6-7.8: each slot's ``top_k`` patches at one timestep (default: mid-episode), both cameras."""
    import matplotlib.pyplot as plt

    trace = load_slot_trace(trace_path)
    cameras = [k.removeprefix("plan_") for k in trace if k.startswith("plan_")]
    steps = len(trace[f"plan_{cameras[0]}"])
    step = steps // 2 if step is None else min(int(step), steps - 1)
    slots = trace[f"plan_{cameras[0]}"].shape[2]
    fig, axes = plt.subplots(len(cameras), slots, figsize=(2.4 * slots, 2.5 * len(cameras)), squeeze=False)
    chosen = {}
    for i, cam in enumerate(cameras):
        plan = trace[f"plan_{cam}"][step]
        for s in range(slots):
            idx = top_patches(plan, s, top_k)
            chosen[f"{cam}/slot{s}"] = idx.tolist()
            ax = axes[i][s]
            draw_patches(ax, trace[f"frames_{cam}"][step], idx, trace["patch_grid"], int(trace["patch_size"]),
                          slot_colour(s))  # fmt: skip
            if i == 0:
                ax.set_title(f"slot {s + 1}")
            if s == 0:
                ax.set_ylabel(CAMERA_LABEL.get(cam, cam))
    fig.suptitle(
        f"{TASK_LABEL.get(task, task)}: the {top_k} highest-scoring patches of each slot, step {step} of "
        f"{steps} (boxes; thickest = highest)"
    )
    fig.tight_layout()
    save_figure(fig, out_png, out_pdf)
    plt.close(fig)
    return {"step": step, "patches": chosen}


def make_slot_sequence_figure(
    trace_path, out_png, out_pdf, *, camera: str = "robot0_eye_in_hand_image", slot: int = 1, frames: int = 8,
    top_k: int = 3, task: str = "square",
) -> dict:  # fmt: skip
    """Fig 7.9: one slot's ``top_k`` patches on ``frames`` evenly spaced steps of the episode."""
    import matplotlib.pyplot as plt

    trace = load_slot_trace(trace_path)
    if f"plan_{camera}" not in trace:
        raise ValueError(f"{trace_path}: no slot plans for camera {camera}")
    plans = trace[f"plan_{camera}"]
    if not 0 <= slot < plans.shape[2]:
        raise ValueError(f"slot {slot} out of range: the pipeline has {plans.shape[2]} slots")
    steps = evenly_spaced(len(plans), frames)
    fig, axes = plt.subplots(1, len(steps), figsize=(2.2 * len(steps), 2.6), squeeze=False)
    for ax, t in zip(axes[0], steps, strict=True):
        draw_patches(ax, trace[f"frames_{camera}"][t], top_patches(plans[t], slot, top_k), trace["patch_grid"],
                      int(trace["patch_size"]), slot_colour(slot))  # fmt: skip
        ax.set_title(f"step {t}")
    fig.suptitle(
        f"{TASK_LABEL.get(task, task)}, {CAMERA_LABEL.get(camera, camera)} camera: slot {slot + 1}'s "
        f"{top_k} highest-scoring patches across an episode"
    )
    fig.tight_layout()
    save_figure(fig, out_png, out_pdf)
    plt.close(fig)
    return {"steps": steps.tolist()}
