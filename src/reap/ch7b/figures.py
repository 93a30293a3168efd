"""Chapter 7b's figures: Fig 7.5 (the target pixel drawn, and its distance-map channel) and
the tracker's drift (tracked against true pixel over an evaluation rollout)."""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from reap.ch7b.data import read_ch7b_shards
from reap.ch7b.goal import distance_map, draw_cross
from reap.core.figures import load_npz, save_figure


def make_goal_modes_figure(shard, out_png, out_pdf, *, alpha: float, cross: int) -> dict:
    """Fig 7.5 on a demonstration's first frame: right, the tracked pixel drawn as a red cross;
    left, the fourth channel, eq. 7.9's inverse distance map around it."""
    import matplotlib.pyplot as plt

    trajectory = read_ch7b_shards([str(shard)], keys=("rgb", "target_px", "target_px_true"))[0]
    rgb, pixel = trajectory["obs"]["rgb"][0], trajectory["obs"]["target_px"][0]
    height, width = rgb.shape[:2]
    fig, (left, right) = plt.subplots(1, 2, figsize=(8, 3))
    image = left.imshow(distance_map(height, width, pixel, alpha), cmap="gray", vmin=0, vmax=1)
    left.set_title(f"distance-map channel (α = {alpha:g} / px)")
    fig.colorbar(image, ax=left, fraction=0.035)
    right.imshow(draw_cross(rgb, pixel, size=cross), interpolation="nearest")
    right.set_title("target pixel drawn")
    for ax in (left, right):
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle("Fig 7.5: the target given to the policy (first frame of a demonstration)")
    fig.tight_layout()
    save_figure(fig, out_png, out_pdf)
    plt.close(fig)
    return {
        "pixel": [float(v) for v in pixel],
        "true_pixel": [float(v) for v in trajectory["obs"]["target_px_true"][0]],
    }


def make_drift_figure(traces: Sequence[str | os.PathLike], labels: Sequence[str], out_png, out_pdf) -> dict:
    """Tracked minus true target pixel (distance, px) over each rollout's camera frames, loss of
    track marked; one line per evaluation trace (trial 0 of each)."""
    import matplotlib.pyplot as plt

    if len(traces) != len(labels):
        raise ValueError(f"{len(traces)} traces but {len(labels)} labels")
    fig, ax = plt.subplots(figsize=(7, 3.2))
    means = {}
    for path, label in zip(traces, labels, strict=True):
        trace = load_npz(path)
        error = np.linalg.norm(trace["tracked_px"] - trace["true_px"], axis=1)
        frames = np.arange(len(error))
        (line,) = ax.plot(frames, error, label=label, linewidth=1.2)
        lost = np.flatnonzero(~trace["tracking"].astype(bool))
        if len(lost):
            ax.axvline(lost[0], color=line.get_color(), linestyle=":", linewidth=1)
        means[label] = float(error.mean())
    ax.set_xlabel("camera frame of evaluation trial 0 (30 Hz)")
    ax.set_ylabel("|tracked − true pixel| (px)")
    ax.set_title("Boosting tracker drift during rollouts (dotted: track lost)")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    save_figure(fig, out_png, out_pdf)
    plt.close(fig)
    return means
