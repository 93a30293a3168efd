"""What the RepL slot figures of chapters 7a and 7b share (Figs 7.6-7.11).

A RepL encoder's transport plan (patches, slots) says how much of each slot's mass each
image patch carries; a slot "attends" to its highest-scoring patches.  Patches are
numbered row-major over the encoder's patch grid (rows, columns), each ``size`` pixels
square, as ``reap.core.nn.repl.RePLModule`` cuts them.
"""

from __future__ import annotations

import numpy as np

SLOT_COLOURS = ("tab:red", "tab:cyan", "tab:orange", "tab:green", "tab:purple", "tab:pink")


def top_patches(plan: np.ndarray, slot: int, k: int = 3) -> np.ndarray:
    """Indices of the ``k`` patches with the highest transport mass for ``slot``, best first."""
    return np.argsort(-plan[:, slot], kind="stable")[:k]


def patch_centres(indices, grid, size: int) -> np.ndarray:
    """(len(indices), 2) pixel centres (x, y) of row-major patch ``indices``."""
    rows, cols = np.divmod(np.asarray(indices, dtype=np.int64), int(grid[1]))
    return np.stack([cols * size + (size - 1) / 2.0, rows * size + (size - 1) / 2.0], axis=-1).astype(np.float64)


def slot_colour(slot: int) -> str:
    return SLOT_COLOURS[slot % len(SLOT_COLOURS)]


def draw_patches(ax, image: np.ndarray, patches: np.ndarray, grid, size: int, colour: str) -> None:
    """``image`` with a box round each patch in ``patches`` (the first, the best, thickest)."""
    import matplotlib.patches as mpatches

    ax.imshow(image, interpolation="nearest")
    cols = int(grid[1])
    for rank, idx in enumerate(patches):
        r, c = divmod(int(idx), cols)
        ax.add_patch(
            mpatches.Rectangle(
                (c * size - 0.5, r * size - 0.5), size, size, fill=False, edgecolor=colour,
                linewidth=2.0 if rank == 0 else 1.2,
            )
        )  # fmt: skip
    ax.set_xticks([])
    ax.set_yticks([])
