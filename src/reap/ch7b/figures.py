"""Chapter 7b's figures: Fig 7.5 (the target pixel drawn, and its distance-map channel), the
tracker's drift (tracked against true pixel over an evaluation rollout), and Figs
7.10-7.11 (where ModifiedDP's RepL slots look when the pixel is drawn on the image and
when it is given as coordinates after the embedding)."""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from reap.ch7b.data import read_ch7b_shards
from reap.ch7b.goal import RED, distance_map, draw_cross
from reap.core.figures import load_npz, load_trace, save_figure
from reap.core.slots import draw_patches, patch_centres, slot_colour, top_patches

BLUE = (0, 90, 255)  # the pixel of a "coords" pipeline, drawn for the reader only (as Figs 7.10-7.11)
SLOT_KEYS = ("slot_frames", "slot_target_px", "slot_caps_px", "slot_plans", "patch_grid", "patch_size")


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


def load_slot_traces(traces: Sequence[str | os.PathLike], modes: Sequence[str]) -> list[dict]:
    if len(traces) != len(modes):
        raise ValueError(f"{len(traces)} traces but {len(modes)} modes")
    out = [load_trace(path, SLOT_KEYS) for path in traces]
    for path, trace in zip(traces, out, strict=True):
        if not len(trace["slot_plans"]):
            raise ValueError(f"{path}: no slot plans recorded")
    return out


def slot_attention(trace: dict, radius: float | None = None) -> dict[str, float]:
    """Where the slots' best patches lie, as shares of (policy step, slot) pairs: within
    ``radius`` pixels (default 1.5 patches) of the target's cap, and of another cap nearer
    than the target's.  The thesis reads Figs 7.10-7.11 as "with coordinates the patches
    attend to multiple mushrooms, with the pixel drawn they cluster around the target"."""
    plans, caps = trace["slot_plans"], trace["slot_caps_px"]
    grid, size = trace["patch_grid"], int(trace["patch_size"])
    radius = 1.5 * size if radius is None else float(radius)
    on_target, on_other = [], []
    for plan, cap_px in zip(plans, caps, strict=True):
        best = patch_centres(np.argmax(plan, axis=0), grid, size)  # (slots, 2)
        dist = np.linalg.norm(best[:, None, :] - cap_px[None, :, :], axis=-1)  # (slots, caps)
        nearest, near = np.argmin(dist, axis=1), dist.min(axis=1) <= radius
        on_target.extend(near & (nearest == 0))
        on_other.extend(near & (nearest != 0))
    return {"target": float(np.mean(on_target)), "other": float(np.mean(on_other))}


def _shown_frame(trace: dict, step: int, mode: str, cross: int) -> np.ndarray:
    """The frame with the target pixel: red where the encoder saw it drawn, blue (for the reader
    only) where the pipeline got it as coordinates."""
    colour = RED if mode == "drawn" else BLUE
    return draw_cross(trace["slot_frames"][step], trace["slot_target_px"][step], size=cross, colour=colour)


def _mode_label(mode: str, attention: dict) -> str:
    given = {"drawn": "pixel drawn", "coords": "pixel coordinates", "map": "distance map"}.get(mode, mode)
    return f"{given}\nbest patch on the target\n{attention['target']:.0%}, another cap {attention['other']:.0%}"


def make_goal_slot_figure(
    traces: Sequence[str | os.PathLike], modes: Sequence[str], out_png, out_pdf, *, step: int | None = None,
    top_k: int = 3, cross: int = 3,
) -> dict:  # fmt: skip
    """Fig 7.10: each slot's ``top_k`` patches at one policy step (default: the middle of the
    shortest trace), one row per goal mode, on the same evaluation trial."""
    import matplotlib.pyplot as plt

    loaded = load_slot_traces(traces, modes)
    length = min(len(t["slot_plans"]) for t in loaded)
    step = length // 2 if step is None else min(int(step), length - 1)
    slots = loaded[0]["slot_plans"].shape[2]
    fig, axes = plt.subplots(len(loaded), slots, figsize=(2.6 * slots + 1.2, 2.1 * len(loaded)), squeeze=False)
    attention = {}
    for row, (trace, mode) in enumerate(zip(loaded, modes, strict=True)):
        attention[mode] = slot_attention(trace)
        for s in range(slots):
            ax = axes[row][s]
            draw_patches(ax, _shown_frame(trace, step, mode, cross), top_patches(trace["slot_plans"][step], s, top_k),
                         trace["patch_grid"], int(trace["patch_size"]), slot_colour(s))  # fmt: skip
            if row == 0:
                ax.set_title(f"slot {s + 1}")
            if s == 0:
                ax.set_ylabel(_mode_label(mode, attention[mode]), fontsize=8)
    fig.suptitle(
        f"Fig 7.10 (simulation): ModifiedDP's {top_k} highest-scoring patches per slot, policy step {step}, "
        "evaluation trial 0\n(red cross: the pixel the encoder sees; blue: given as coordinates, drawn for the reader)",
        fontsize=9,
    )
    fig.tight_layout()
    save_figure(fig, out_png, out_pdf)
    plt.close(fig)
    return {"step": step, "slot_attention": attention}


def make_goal_slot_sequence_figure(
    traces: Sequence[str | os.PathLike], modes: Sequence[str], out_png, out_pdf, *, slot: int = 0, frames: int = 6,
    top_k: int = 3, cross: int = 3,
) -> dict:  # fmt: skip
    """Fig 7.11: one slot's ``top_k`` patches on ``frames`` evenly spaced policy steps, one row per mode."""
    import matplotlib.pyplot as plt

    loaded = load_slot_traces(traces, modes)
    slots = loaded[0]["slot_plans"].shape[2]
    if not 0 <= slot < slots:
        raise ValueError(f"slot {slot} out of range: the pipeline has {slots} slots")
    columns = min(int(frames), min(len(t["slot_plans"]) for t in loaded))
    fig, axes = plt.subplots(len(loaded), columns, figsize=(2.3 * columns + 1.2, 2.1 * len(loaded)), squeeze=False)
    shown = {}
    for row, (trace, mode) in enumerate(zip(loaded, modes, strict=True)):
        steps = np.linspace(0, len(trace["slot_plans"]) - 1, num=columns).round().astype(int)
        shown[mode] = steps.tolist()
        for col, t in enumerate(steps):
            ax = axes[row][col]
            draw_patches(ax, _shown_frame(trace, t, mode, cross), top_patches(trace["slot_plans"][t], slot, top_k),
                         trace["patch_grid"], int(trace["patch_size"]), slot_colour(slot))  # fmt: skip
            ax.set_title(f"step {t}", fontsize=8)
            if col == 0:
                ax.set_ylabel(_mode_label(mode, slot_attention(trace)), fontsize=8)
    fig.suptitle(
        f"Fig 7.11 (simulation): ModifiedDP's slot {slot + 1} across evaluation trial 0 "
        f"({top_k} highest-scoring patches; red: pixel drawn, blue: coordinates)",
        fontsize=9,
    )
    fig.tight_layout()
    save_figure(fig, out_png, out_pdf)
    plt.close(fig)
    return {"steps": shown}
