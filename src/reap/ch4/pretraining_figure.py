"""Fig 4.pretraining: whether pre-training on random trajectories helps, in six panels read from
the per-variant probe.json files (reap.ch4.probe) and the variants' eval.json files.

    (a) success per variant, mean ± std over seeds, the thesis's Table 4.2 number beside it
    (b) what a linear probe reads from the latent: R^2 of the gripper-frame offset and yaw,
        the VAE as the joint stage received it against the final model
    (c) held-out reconstruction error of the same two
    (d) the joint stage's BC loss per epoch
    (e) coverage: where the expert's and the random trajectories' frames lie (distance to the
        mushroom), and the share of held-out expert frames near a random one
    (f) the settings each variant trained with
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from reap.ch4.analysis import (
    APPROACH_LABEL,
    APPROACHES,
    OBSERVATIONS,
    RANDOMISATION_LABEL,
    RANDOMISATIONS,
    summarise,
)
from reap.core import tables
from reap.core.figures import EXPERT_COLOUR, save_figure

APPROACH_COLOUR = {"expert_only": "#8c8c8c", "random_expert": "#1f77b4"}
RANDOMISATION_STYLE = {"partial": "--", "full": "-"}
RANDOM_COLOUR = "#9467bd"
# (label, probe.json targets averaged into it): yaw is read through its sine and cosine
R2_TARGETS = (("dx", ("dx",)), ("dy", ("dy",)), ("dz", ("dz",)), ("yaw", ("sin_yaw", "cos_yaw")))
R2_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728")
MODELS = (("vae_stage", "VAE as the joint stage received it"), ("final", "final model"))


def load_probes(paths: Sequence[str | os.PathLike]) -> list[dict]:
    """The probe.json files, in the thesis's row order (observation, randomisation, approach)."""
    if not paths:
        raise ValueError("make_pretraining_figure: no probe.json files given")
    probes = []
    for path in paths:
        probe = json.loads(Path(path).read_text(encoding="utf-8"))
        missing = [k for k in ("variant", "seed", "models", "coverage", "stages", "hyperparameters") if k not in probe]
        if missing:
            raise ValueError(f"{path}: probe.json lacks {', '.join(missing)}")
        probes.append(probe)

    def idx(seq, v):
        return seq.index(v) if v in seq else len(seq)

    return sorted(
        probes,
        key=lambda p: (
            idx(OBSERVATIONS, p.get("observation")),
            idx(RANDOMISATIONS, p.get("randomisation")),
            idx(APPROACHES, p.get("approach")),
            p["variant"],
        ),
    )


def _label(approach, randomisation, observation, variant, sep="\n") -> str:
    if approach not in APPROACH_LABEL or randomisation not in RANDOMISATION_LABEL:
        return variant
    text = f"{APPROACH_LABEL[approach]}{sep}{RANDOMISATION_LABEL[randomisation]}"
    return text + (f"{sep}depth" if observation == "depth" else "")


def _probe_label(p: dict, sep="\n") -> str:
    return _label(p.get("approach"), p.get("randomisation"), p.get("observation"), p["variant"], sep)


def _mean_r2(r2: dict, keys) -> float:
    values = [r2.get(k) for k in keys if r2.get(k) is not None]
    return float(np.mean(values)) if values else float("nan")


def _bar_values(ax, xs, values, fmt="{:.0f}", size=7, above=None) -> None:
    """Each bar's value over it (over its error bar, ``above``, where it has one)."""
    above = np.zeros(len(values)) if above is None else np.nan_to_num(above)
    for x, v, up in zip(xs, values, above):
        if np.isfinite(v):
            ax.text(x, v + up, fmt.format(v), ha="center", va="bottom", fontsize=size)


def _success_panel(ax, rows: list[dict]) -> None:
    x = np.arange(len(rows))
    mean = np.array([r["success_mean_pct"] for r in rows], float)
    std = np.array([np.nan if r["success_std_pct"] is None else r["success_std_pct"] for r in rows], float)
    thesis = np.array([np.nan if r["thesis_success_pct"] is None else r["thesis_success_pct"] for r in rows], float)
    colours = [APPROACH_COLOUR.get(r["approach"], "#555555") for r in rows]
    ax.bar(x - 0.18, mean, 0.36, yerr=np.nan_to_num(std), capsize=3, color=colours, label="reproduced (mean ± std)")
    ax.bar(x + 0.18, thesis, 0.36, color="white", edgecolor="black", hatch="//", label="thesis, Table 4.2")
    _bar_values(ax, x - 0.18, mean, above=std)
    _bar_values(ax, x + 0.18, thesis)
    ax.set_xticks(x, [_label(r["approach"], r["randomisation"], r["observation"], r["variant"]) for r in rows])
    ax.set_ylim(0, 112)
    ax.set_ylabel("success rate [%]")
    n_seeds = sorted({r["n_seeds"] for r in rows})
    ax.set_title(f"(a) Success on the evaluation episodes ({', '.join(map(str, n_seeds))} seeds)")
    ax.legend(loc="lower right", fontsize="small")


def _r2_panel(ax, probes: list[dict]) -> None:
    n = len(R2_TARGETS) * len(MODELS)
    width = 0.8 / n
    lowest = 0.0
    for i, p in enumerate(probes):
        for j, (_, keys) in enumerate(R2_TARGETS):
            for k, (model, _) in enumerate(MODELS):
                value = _mean_r2(p["models"][model]["r2"], keys)
                if not np.isfinite(value):
                    continue
                lowest = min(lowest, value)
                pos = i - 0.4 + width * (j * len(MODELS) + k + 0.5)
                final = model == "final"
                ax.bar(
                    pos,
                    value,
                    width,
                    color=R2_COLOURS[j],
                    alpha=1.0 if final else 0.45,
                    hatch=None if final else "//",
                    edgecolor="white" if final else R2_COLOURS[j],
                )
    ax.axhline(0, color="black", lw=0.8)
    ax.set_ylim(max(-1.0, lowest - 0.05), 1.4)  # room for the legend above the bars
    ax.set_yticks([t for t in (-1.0, -0.5, 0.0, 0.2, 0.4, 0.6, 0.8, 1.0) if t >= max(-1.0, lowest - 0.05)])
    ax.set_xticks(np.arange(len(probes)), [_probe_label(p) for p in probes])
    ax.set_ylabel("held-out R² of a linear probe on μ")
    ax.set_title("(b) What the latent holds: mushroom offset (gripper frame) and yaw")
    from matplotlib.patches import Patch

    handles = [Patch(color=c, label=t) for (t, _), c in zip(R2_TARGETS, R2_COLOURS)]
    handles += [
        Patch(facecolor="lightgrey", edgecolor="grey", hatch="//", alpha=0.6, label="before the joint stage"),
        Patch(facecolor="grey", label="final model"),
    ]
    ax.legend(handles=handles, loc="upper center", fontsize="x-small", ncol=3)


def _recon_panel(ax, probes: list[dict]) -> None:
    x = np.arange(len(probes))
    top = 0.0
    for k, (model, label) in enumerate(MODELS):
        values = np.array([p["models"][model]["recon_mse_val"] for p in probes], float)
        colours = [APPROACH_COLOUR.get(p.get("approach"), "#555555") for p in probes]
        pos = x - 0.18 + 0.36 * k
        ax.bar(
            pos,
            values,
            0.36,
            color=colours,
            alpha=1.0 if model == "final" else 0.45,
            hatch=None if model == "final" else "//",
            edgecolor="white" if model == "final" else "black",
            label=label,
        )
        _bar_values(ax, pos, values, "{:.3g}", 6)
        top = max(top, float(np.nanmax(values)) if np.isfinite(values).any() else 0.0)
    ax.set_ylim(0, 1.3 * top if top > 0 else 1.0)  # room for the legend above the bars
    ax.set_xticks(x, [_probe_label(p) for p in probes])
    ax.set_ylabel("MSE per pixel, decoder(μ) vs image")
    ax.set_title("(c) Held-out reconstruction: does the joint stage undo the VAE?")
    ax.legend(loc="upper center", fontsize="small", ncol=2)


def _loss_panel(ax, probes: list[dict]) -> None:
    for p in probes:
        rows = p["stages"]["joint"]["epochs"]
        if not rows:
            continue
        epochs = [r["epoch"] for r in rows]
        colour = APPROACH_COLOUR.get(p.get("approach"), "#555555")
        style = RANDOMISATION_STYLE.get(p.get("randomisation"), ":")
        ax.plot(
            epochs, [r["val_bc_loss"] for r in rows], style, color=colour, marker="o", ms=3, label=_probe_label(p, ", ")
        )
        ax.plot(epochs, [r["train_bc_loss"] for r in rows], style, color=colour, lw=0.8, alpha=0.4)
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("joint-stage epoch")
    ax.set_ylabel("BC loss (normalised actions)")
    ax.set_title("(d) Joint stage: held-out BC loss (thin: training)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")


def _coverage_panel(ax, probes: list[dict]) -> None:
    by_randomisation: dict[str, dict] = {}
    for p in probes:  # the same shards for every approach of a randomisation: one coverage each
        by_randomisation.setdefault(p.get("randomisation") or p["variant"], p["coverage"])
    series = (
        ("expert", "horizontal_mm", EXPERT_COLOUR, "o"),
        ("random", "horizontal_mm", RANDOM_COLOUR, "o"),
        ("expert", "dz_mm", EXPERT_COLOUR, "s"),
        ("random", "dz_mm", RANDOM_COLOUR, "s"),
    )
    top = 0.0
    for i, cov in enumerate(by_randomisation.values()):
        for j, (kind, key, colour, marker) in enumerate(series):
            q = cov[kind][key]
            x = i - 0.3 + 0.2 * j
            ax.plot([x, x], [q["p10"], q["p90"]], color=colour, lw=3, alpha=0.6)
            ax.plot(x, q["p50"], marker=marker, color=colour, ms=6)
            top = max(top, q["p90"])
        share = 100.0 * cov["val_share_within_radius"]
        radius = cov.get("radius_mm", 10.0)
        ax.text(
            i,
            1.0,
            f"{share:.0f}% of held-out expert frames\nwithin {radius:.0f} mm of a random frame",
            transform=ax.get_xaxis_transform(),
            ha="center",
            va="top",
            fontsize=7,
        )
    ax.axhline(0, color="black", lw=0.6)
    ax.set_xticks(
        np.arange(len(by_randomisation)), [RANDOMISATION_LABEL.get(r, r) + " randomisation" for r in by_randomisation]
    )
    ax.set_xlim(-0.6, len(by_randomisation) - 0.4)
    bottom, _ = ax.get_ylim()
    ax.set_ylim(bottom, top + 0.35 * (top - bottom + 1.0))
    ax.set_ylabel("mushroom relative to the gripper [mm]")
    ax.set_title("(e) Coverage: frames' distance to the mushroom (10-50-90 %)")
    from matplotlib.lines import Line2D

    handles = [
        Line2D([], [], color=EXPERT_COLOUR, lw=3, label="expert"),
        Line2D([], [], color=RANDOM_COLOUR, lw=3, label="random (OU)"),
        Line2D([], [], color="black", marker="o", ls="", label="horizontal distance"),
        Line2D([], [], color="black", marker="s", ls="", label="dz (mushroom − gripper)"),
    ]
    ax.legend(handles=handles, loc="lower right", fontsize="x-small", ncol=2)


def _settings_panel(ax, probes: list[dict]) -> None:
    ax.axis("off")
    rows = []
    for p in probes:
        h = p["hyperparameters"]
        e = h["epochs"]
        stage1 = "–" if p.get("pretrain_random") is False else str(e.get("random_vae"))
        rows.append(
            [
                _probe_label(p, ", "),
                f"{h['lr']:.2g}",
                str(h["latent_dim"]),
                f"{h['kl_weight']:.2g}",
                str(h["batch_size"]),
                f"{stage1} / {e.get('expert_vae')} / {e.get('joint')}",
            ]
        )
    table = ax.table(
        cellText=rows,
        colLabels=["variant", "lr", "latent\ndim", "KL\nweight", "batch", "epochs\nrandom / expert / joint"],
        colWidths=[0.3, 0.1, 0.1, 0.1, 0.1, 0.3],
        loc="center",
        cellLoc="center",
    )
    table.auto_set_font_size(False)
    table.set_fontsize(8)
    table.scale(1.0, 1.8)
    seeds = sorted({p["seed"] for p in probes})
    ax.set_title(f"(f) Settings trained with (seed {', '.join(map(str, seeds))}; tuned values where a study ran)")


def make_pretraining_figure(
    probes: Sequence[str | os.PathLike],
    evals: Sequence[str | os.PathLike],
    out_png: str | os.PathLike,
    out_pdf: str | os.PathLike,
) -> None:
    """The six panels (module docstring) from probe.json and eval.json files, as PNG and PDF."""
    from matplotlib.figure import Figure  # no pyplot: no global state, Agg canvas

    tables.require_evals(evals, "make_pretraining_figure")
    records = load_probes(probes)
    rows = summarise(evals)
    order = {p["variant"]: i for i, p in enumerate(records)}
    rows.sort(key=lambda r: order.get(r["variant"], len(order)))

    fig = Figure(figsize=(13.0, 13.0), layout="constrained")
    axes = fig.subplots(3, 2)
    _success_panel(axes[0, 0], rows)
    _r2_panel(axes[0, 1], records)
    _recon_panel(axes[1, 0], records)
    _loss_panel(axes[1, 1], records)
    _coverage_panel(axes[2, 0], records)
    _settings_panel(axes[2, 1], records)
    fig.suptitle("Pre-training on random trajectories: the VAE before and after the joint stage")
    save_figure(fig, out_png, out_pdf)
