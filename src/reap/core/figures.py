"""What every chapter's figures share: colours, atomic PNG + PDF output, trace panels.

Figures are drawn on a bare ``matplotlib.figure.Figure`` (no pyplot: no global state, an
Agg canvas) and written atomically, the PDF without creation dates so that a rerun on
the same data gives the same file.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from reap.core.io import atomic_write

EXPERT_COLOUR = "#ff8c00"  # orange, as in the thesis


def save_figure(fig, out_png: str | os.PathLike, out_pdf: str | os.PathLike) -> None:
    """Write ``fig`` as PNG (150 dpi) and PDF, each atomically."""
    atomic_write(out_png, lambda tmp: fig.savefig(tmp, format="png", dpi=150))
    atomic_write(out_pdf, lambda tmp: fig.savefig(tmp, format="pdf", metadata={"CreationDate": None, "ModDate": None}))


def load_npz(path: str | os.PathLike) -> dict[str, np.ndarray]:
    with np.load(path) as npz:
        return {k: np.asarray(npz[k]) for k in npz.files}


def load_trace(trace, keys: Sequence[str]) -> dict[str, np.ndarray]:
    """A trace (.npz path or mapping) as arrays, checked to hold every key in ``keys``."""
    is_path = isinstance(trace, (str, os.PathLike))
    data = load_npz(trace) if is_path else {k: np.asarray(v) for k, v in dict(trace).items()}
    missing = [k for k in keys if k not in data]
    if missing:
        raise ValueError(f"{trace if is_path else 'trace'}: trace lacks {', '.join(missing)}")
    return data


def agent_label(trace) -> str:
    """'agent (<variant>, seed <k>)' from a results/<chapter>/<variant>/seed<k>/trace.npz path."""
    if isinstance(trace, (str, os.PathLike)):
        p = Path(trace)
        if p.parent.name.startswith("seed") and p.parent.parent.name:
            return f"agent ({p.parent.parent.name}, {p.parent.name.replace('seed', 'seed ')})"
    return "agent"


def draw_trace_panels(
    fig,
    panels: Sequence[tuple[str, str, float]],
    expert: Mapping,
    agent: Mapping,
    *,
    agent_colour: str,
    agent_name: str,
    step_keys: Sequence[str] = (),
):
    """One panel per (key, axis label, scale): the expert's and the agent's trace over time.

    Keys in ``step_keys`` are drawn as steps (a binary state such as the gripper's).
    Returns the axes, top to bottom.
    """
    axes = fig.subplots(len(panels), 1, sharex=True)
    for ax, (key, label, scale) in zip(axes, panels):
        draw = ax.step if key in step_keys else ax.plot
        kw = {"where": "post"} if key in step_keys else {}
        draw(expert["t"], expert[key] * scale, color=EXPERT_COLOUR, lw=1.8, label="expert", **kw)
        draw(agent["t"], agent[key] * scale, color=agent_colour, lw=1.8, label=agent_name, **kw)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize="small", frameon=False)
    axes[-1].set_xlabel("time [s]")
    return axes
