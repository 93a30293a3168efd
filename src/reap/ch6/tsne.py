"""Fig 6.10: t-SNE of the embeddings the target-position decoder reads, one panel per model.

Each panel is the model's embeddings of the expert demonstration's frames (embeddings.npz
from reap.ch6.evaluate), consecutive steps joined and coloured by step, so whether the
embedding moves steadily along the approach can be seen.
"""

from __future__ import annotations

import os
from collections.abc import Mapping

import numpy as np

from reap.core.figures import load_npz, save_figure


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
