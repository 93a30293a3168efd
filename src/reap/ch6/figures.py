"""Chapter 6's figures from evaluation outputs: Fig 6.8 (each model's offline predictions of
the target position on the expert demonstration) and Fig 6.9 (expert vs agent rollout from
the same start); `make_figures` draws them with Fig 6.10 (``reap.ch6.tsne``).

Inputs are the files reap.ch6.evaluate writes per approach: trace.npz, offline.npz and
embeddings.npz.  Nothing here trains or rolls out.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from reap.ch6.analysis import THESIS_TABLE_6_2
from reap.ch6.tsne import make_embedding_figure
from reap.core.figures import EXPERT_COLOUR, load_npz, save_figure

AGENT_COLOUR = "#5fb4e6"  # sky blue, as in chapter 5's figures
VARIANT_COLOURS = {"yolo-vs": "#8172b2", "cnn-c2f": "#c44e52", "vq-norec": "#55a868", "vq-rec": AGENT_COLOUR}
AXES = (("x", 0), ("y", 1), ("z", 2))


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
