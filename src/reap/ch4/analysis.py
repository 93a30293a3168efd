"""Chapter 4 outputs: Table 4.2 (success rates with the thesis's numbers beside them) and
Fig 4.5 (expert vs agent trajectories and finger force on the same episode).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence

import numpy as np

from reap.core import tables
from reap.core.figures import agent_label, draw_trace_panels, load_trace, save_figure
from reap.core.io import atomic_write_text
from reap.core.tables import markdown as md

APPROACHES = ("expert_only", "random_expert")
RANDOMISATIONS = ("partial", "full")
OBSERVATIONS = ("gray", "depth")

APPROACH_LABEL = {"expert_only": "Expert only", "random_expert": "Random + Expert"}
RANDOMISATION_LABEL = {"partial": "Partial", "full": "Full"}
OBSERVATION_LABEL = {"gray": "Grayscale", "depth": "Depth (noisy)"}

# Thesis Table 4.2 (grayscale input, 50 rollouts each), success rate in percent. The thesis
# gives no numbers for depth input, only that those agents "succeed at high rates".
THESIS_TABLE_4_2 = {
    ("expert_only", "partial", "gray"): 90.0,
    ("expert_only", "full", "gray"): 58.0,
    ("random_expert", "partial", "gray"): 96.0,
    ("random_expert", "full", "gray"): 78.0,
}


CSV_COLUMNS = [
    "variant",
    "approach",
    "randomisation",
    "observation",
    "seeds",
    "n_seeds",
    "episodes_per_seed",
    "episodes_total",
    *tables.success_columns("_pct"),
    "thesis_success_pct",
    "difference_pct",
    "inference_ms_mean",
]


def _approach_of(record: Mapping) -> str:
    if record.get("approach") in APPROACHES:
        return record["approach"]
    if isinstance(record.get("pretrain_random"), bool):
        return "random_expert" if record["pretrain_random"] else "expert_only"
    head = str(record.get("variant", "")).split("-")[0]
    return head if head in APPROACHES else "unknown"


EVAL_KEYS = ("variant", "seed", "randomisation", "observation", "successes")


def summarise(eval_paths: Sequence[str | os.PathLike]) -> list[dict]:
    """One row per variant: success over seeds, pooled Wilson interval, thesis value."""
    grouped = tables.group_by_variant(tables.load_eval(path, EVAL_KEYS) for path in eval_paths)
    rows = []
    for variant, recs in grouped.items():
        for key in ("randomisation", "observation"):
            values = {r[key] for r in recs}
            if len(values) != 1:
                raise ValueError(f"variant {variant}: mixed {key} across seeds: {sorted(values)}")
        approach = _approach_of(recs[0])
        randomisation, observation = recs[0]["randomisation"], recs[0]["observation"]

        success = tables.success_over_seeds(recs, scale=100.0)  # Table 4.2 is in percent
        thesis = THESIS_TABLE_4_2.get((approach, randomisation, observation))
        inference = [float(r["inference_ms_mean"]) for r in recs if r.get("inference_ms_mean") is not None]
        rows.append(
            {
                "variant": variant,
                "approach": approach,
                "randomisation": randomisation,
                "observation": observation,
                "seeds": success.seeds_text(),
                "n_seeds": len(recs),
                "episodes_per_seed": success.trials_span(),
                "episodes_total": success.total,
                **success.columns("_pct"),
                "thesis_success_pct": thesis,
                "difference_pct": tables.versus_thesis(success.mean, thesis),
                "inference_ms_mean": float(np.mean(inference)) if inference else None,
                "episode_seeds": sorted({r.get("episode_seed") for r in recs if r.get("episode_seed") is not None}),
            }
        )

    def order(row):
        def idx(seq, v):
            return seq.index(v) if v in seq else len(seq)

        return (
            idx(OBSERVATIONS, row["observation"]),
            idx(APPROACHES, row["approach"]),
            idx(RANDOMISATIONS, row["randomisation"]),
            row["variant"],
        )

    return sorted(rows, key=order)


def _csv_text(rows: Sequence[Mapping]) -> str:
    return tables.csv_text(rows, CSV_COLUMNS, lambda col: 3 if col == "inference_ms_mean" else 2)


def _md_text(rows: Sequence[Mapping]) -> str:
    lines = [
        (
            "**Table 4.2** Success rate of the VAE + MLP behavioural-cloning agents in the simulated "
            "mushroom-picking task, reproduced beside the thesis's numbers."
        ),
        "",
        (
            "| Approach | Randomisation | Observation | Success (%) mean ± std | 95% CI (%) "
            "| Seeds | Episodes / seed | Thesis (%) | Δ (pp) | Inference (ms) |"
        ),
        "|---|---|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            md.row(
                [
                    APPROACH_LABEL.get(r["approach"], r["variant"]),
                    RANDOMISATION_LABEL.get(r["randomisation"], r["randomisation"]),
                    OBSERVATION_LABEL.get(r["observation"], r["observation"]),
                    md.plus_minus(r["success_mean_pct"], r["success_std_pct"], 1),
                    md.interval(r["ci95_low_pct"], r["ci95_high_pct"], 1),
                    str(r["n_seeds"]),
                    str(r["episodes_per_seed"]),
                    md.number(r["thesis_success_pct"], 0),
                    md.signed(r["difference_pct"], 1),
                    md.number(r["inference_ms_mean"], 2),
                ]
            )
        )
    episode_seeds = sorted({s for r in rows for s in r["episode_seeds"]})
    if len(episode_seeds) == 1:
        pairing = (
            f"Every variant and seed is evaluated on the same episodes (episode seed "
            f"{episode_seeds[0]}), so the comparisons are paired."
        )
    elif episode_seeds:
        pairing = f"Evaluation episode seeds differ between rows ({episode_seeds}): comparisons are not paired."
    else:
        pairing = ""
    lines += [
        "",
        "Success: mean ± sample standard deviation (ddof = 1) over seeds of each seed's success "
        "rate. 95% CI: Wilson score interval over all episodes of all seeds pooled. "
        "Thesis: Table 4.2 (grayscale input, 50 rollouts, one number per row); the thesis gives no "
        f'number for depth input (only "high success rates"), hence {md.DASH}. '
        "Δ: reproduced mean − thesis, in percentage points. Inference: mean batch-1 policy "
        f"latency during the rollouts. {pairing}".rstrip(),
        "",
    ]
    return "\n".join(lines)


def make_table(
    eval_paths: Sequence[str | os.PathLike], out_csv: str | os.PathLike, out_md: str | os.PathLike
) -> list[dict]:
    """Table 4.2 from per-seed eval.json files, as CSV and Markdown (each written atomically)."""
    tables.require_evals(eval_paths, "make_table")
    rows = summarise(eval_paths)
    atomic_write_text(out_csv, _csv_text(rows))
    atomic_write_text(out_md, _md_text(rows))
    return rows


# --------------------------------------------------------------------------------------
# Fig 4.5
# --------------------------------------------------------------------------------------

AGENT_COLOUR = "#00b7eb"  # cyan, as in the thesis

# (npz key, axis label, scale applied to the stored SI value)
TRACE_PANELS = (
    ("x", "x [mm]", 1000.0),
    ("z", "z [mm]", 1000.0),
    ("yaw", "yaw [deg]", 180.0 / math.pi),
    ("finger_force", "finger force [N]", 1.0),
)
TRACE_KEYS = ("t",) + tuple(k for k, _, _ in TRACE_PANELS)


def make_trajectory_figure(
    agent_trace,
    expert_trace,
    out_png: str | os.PathLike,
    out_pdf: str | os.PathLike,
    *,
    title: str | None = None,
) -> None:
    """Fig 4.5: x, z, yaw and finger force over time, expert (orange) and agent (cyan).

    Traces are .npz paths (or mappings) with t [s], x, z [m], yaw [rad], finger_force [N],
    recorded on the same evaluation episode.
    """
    from matplotlib.figure import Figure  # no pyplot: no global state, Agg canvas

    agent, expert = load_trace(agent_trace, TRACE_KEYS), load_trace(expert_trace, TRACE_KEYS)
    fig = Figure(figsize=(6.4, 7.2), layout="constrained")
    draw_trace_panels(fig, TRACE_PANELS, expert, agent, agent_colour=AGENT_COLOUR, agent_name=agent_label(agent_trace))
    fig.suptitle(title or "Fig 4.5: expert vs trained agent on the same episode")
    save_figure(fig, out_png, out_pdf)
