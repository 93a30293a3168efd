"""The simulated gripper's grasp envelope: how far from the ideal grasp point servoing may
end and the replayed manipulation still pick the mushroom.

This is the analogue's calibration curve against the thesis's account of the real soft
gripper (§6.4): "a suboptimal alignment in the x-y plane is usually less of a problem as
small discrepancies are passively corrected.  However, even a few millimetres of deviation
from the proper z-position can lead to poor grasping leading to the mushroom slipping off
the fingers."

Measurement.  For every cell of a grid of end-point offsets (a horizontal distance dxy
and a height dz, both relative to the grasp point; dz > 0 is too high), the gripper is
put at that offset on `trials` clusters and the expert demonstration's manipulation
segment (grasp, twist, lift) is replayed from there, exactly as an evaluation trial does
once servoing ends.  Trial k of every cell uses the same cluster (episode_rng(seed, k),
2 + k mod 4 mushrooms, the same drift and light) and the same direction of the horizontal
offset, so cells differ by the offset alone.

Tolerances.  A direction's tolerance is the largest offset up to which every grid point,
from the ideal grasp outwards, succeeds on at least `threshold` of its trials.  They are
the thresholds chapter 6's failure causes are read against (``reap.ch6.causes``).
"""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence

import numpy as np
from tqdm import tqdm

from reap.ch6.causes import XY_TOLERANCE, Z_TOLERANCE
from reap.ch6.replay import ManipulationSegment, replay
from reap.ch6.servoing import CLUSTER_SIZES
from reap.core.seeding import episode_rng

THESIS_STATEMENT = (
    "thesis §6.4: x-y discrepancies are passively corrected; a few mm of z deviation makes the mushroom slip off"
)


def trial_direction(seed: int, index: int) -> float:
    """The horizontal offset's direction (rad) in trial ``index``: one per trial, shared by every cell."""
    return float(np.random.default_rng([int(seed), int(index), 0x6E7]).uniform(0.0, 2.0 * np.pi))


def grasp_envelope(
    segment: ManipulationSegment,
    dxy_mm: Sequence[float],
    dz_mm: Sequence[float],
    trials: int,
    seed: int,
    *,
    env=None,
) -> dict:
    """Success of the replayed manipulation on a (dz, dxy) grid of servo end points.

    Returns dxy_mm, dz_mm, successes (len(dz), len(dxy), trials) 0/1, success_rate
    (len(dz), len(dxy)), cluster_sizes (trials,), directions_rad (trials,), seed.
    """
    from reap.ch6.env import GantryPickEnv

    dxy = np.asarray(dxy_mm, np.float64)
    dz = np.asarray(dz_mm, np.float64)
    owned = env is None
    env = env or GantryPickEnv()
    sizes = [CLUSTER_SIZES[k % len(CLUSTER_SIZES)] for k in range(int(trials))]
    directions = [trial_direction(seed, k) for k in range(int(trials))]
    hits = np.zeros((len(dz), len(dxy), int(trials)), np.int64)
    cells = [(i, j) for i in range(len(dz)) for j in range(len(dxy))]
    try:
        for i, j in tqdm(cells, desc="grasp envelope", unit="cell", file=sys.stderr, mininterval=2.0):
            for k in range(int(trials)):
                a = directions[k]
                offset = np.array([dxy[j] * np.cos(a), dxy[j] * np.sin(a), dz[i]]) * 1e-3
                env.reset(options={"rng": episode_rng(seed, k), "n_mushrooms": sizes[k], "start": offset})
                hits[i, j, k] = int(replay(env, segment, trace=False)["success"])
    finally:
        if owned:
            env.close()
    return {
        "dxy_mm": dxy,
        "dz_mm": dz,
        "successes": hits,
        "success_rate": hits.mean(axis=2) if trials else np.full((len(dz), len(dxy)), np.nan),
        "cluster_sizes": np.asarray(sizes, np.int64),
        "directions_rad": np.asarray(directions),
        "seed": int(seed),
    }


def _reach(offsets: np.ndarray, rates: np.ndarray, threshold: float) -> float | None:
    """The largest offset reached from 0 outwards with every point at >= threshold (None: not even 0)."""
    order = np.argsort(np.abs(offsets))
    reached = None
    for idx in order:
        if rates[idx] < threshold:
            break
        reached = float(abs(offsets[idx]))
    return reached


def tolerances(envelope: Mapping, threshold: float = 0.5) -> dict:
    """The envelope's reach (mm) in x-y at the ideal height and in z above and below on the axis."""
    dxy, dz, rate = envelope["dxy_mm"], envelope["dz_mm"], envelope["success_rate"]
    if 0.0 not in dz or 0.0 not in dxy:
        raise ValueError("the envelope grid must hold dz = 0 and dxy = 0 to read tolerances from it")
    row, col = int(np.flatnonzero(dz == 0.0)[0]), int(np.flatnonzero(dxy == 0.0)[0])
    above, below = dz >= 0, dz <= 0
    return {
        "threshold": float(threshold),
        "xy_mm": _reach(dxy, rate[row], threshold),
        "z_above_mm": _reach(dz[above], rate[above, col], threshold),
        "z_below_mm": _reach(dz[below], rate[below, col], threshold),
        "grid_limits_mm": {"dxy": float(np.max(np.abs(dxy))), "z_above": float(dz.max()), "z_below": float(-dz.min())},
    }


def envelope_record(envelope: Mapping, threshold: float = 0.5) -> dict:
    """What envelope.json holds: the grid, the per-cell rates and the tolerances read from it."""
    return {
        "dxy_mm": [float(v) for v in envelope["dxy_mm"]],
        "dz_mm": [float(v) for v in envelope["dz_mm"]],
        "success_rate": np.asarray(envelope["success_rate"]).tolist(),
        "successes": np.asarray(envelope["successes"]).tolist(),
        "trials_per_cell": int(np.asarray(envelope["successes"]).shape[-1]),
        "cluster_sizes": [int(v) for v in envelope["cluster_sizes"]],
        "seed": int(envelope["seed"]),
        "tolerances": tolerances(envelope, threshold),
        # the fixed thresholds of the provisional causes evaluation writes (reap.ch6.causes)
        "failure_classification_mm": {"xy": XY_TOLERANCE * 1e3, "z": Z_TOLERANCE * 1e3},
        "thesis": THESIS_STATEMENT,
    }


def make_envelope_figure(record: Mapping, out_png, out_pdf) -> None:
    """Success vs the servo end point's offset: the grid as a heat map, and its two axes as curves."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from reap.core.figures import save_figure

    dxy, dz = np.asarray(record["dxy_mm"]), np.asarray(record["dz_mm"])
    rate = np.asarray(record["success_rate"], np.float64)
    tol, edge = record["tolerances"], record["tolerances"]["grid_limits_mm"]

    def reach(key: str, limit: float) -> str:
        value = tol[key]
        if value is None:
            return "not even at 0"
        return f"≥ {value:g} mm (the grid's edge)" if value >= limit else f"{value:g} mm"

    fig, (ax_map, ax_z, ax_xy) = plt.subplots(1, 3, figsize=(13.5, 4.2), gridspec_kw={"width_ratios": [1.3, 1, 1]})
    im = ax_map.imshow(rate, origin="lower", cmap="viridis", vmin=0.0, vmax=1.0, aspect="auto")
    ax_map.set_xticks(range(len(dxy)), [f"{v:g}" for v in dxy])
    ax_map.set_yticks(range(len(dz)), [f"{v:+g}" for v in dz])
    for i in range(len(dz)):
        for j in range(len(dxy)):
            ax_map.text(j, i, f"{rate[i, j]:.0%}", ha="center", va="center", fontsize=7,
                        color="black" if rate[i, j] > 0.6 else "white")  # fmt: skip
    ax_map.set_xlabel("horizontal offset from the grasp point (mm)")
    ax_map.set_ylabel("height offset (mm; + too high)")
    n = record["trials_per_cell"]
    ax_map.set_title(f"success of the replayed grasp ({n} cluster{'s' if n != 1 else ''} per cell)")
    fig.colorbar(im, ax=ax_map, fraction=0.046, pad=0.04)

    col, row = int(np.flatnonzero(dxy == 0.0)[0]), int(np.flatnonzero(dz == 0.0)[0])
    ax_z.plot(dz, rate[:, col], "o-", color="#1f77b4", label="simulated gripper, on the axis")
    ax_z.axvspan(
        -3, 3, color="#d62728", alpha=0.12, label="thesis: the real gripper tolerates 'a few mm' in z (±3 mm drawn)"
    )
    if tol["z_above_mm"] is not None and tol["z_below_mm"] is not None:  # the failure causes' z thresholds
        ax_z.axvline(tol["z_above_mm"], color="grey", ls=":", lw=1,
                     label=f"z failure beyond +{tol['z_above_mm']:g} / −{tol['z_below_mm']:g} mm")  # fmt: skip
        ax_z.axvline(-tol["z_below_mm"], color="grey", ls=":", lw=1)
    ax_z.set_xlabel("height offset (mm; + too high)")
    ax_z.set_ylabel("success")
    ax_z.set_ylim(-0.05, 1.05)
    ax_z.set_title(f"z: holds {reach('z_below_mm', edge['z_below'])} below, {reach('z_above_mm', edge['z_above'])} above",
                   fontsize=9)  # fmt: skip
    ax_z.legend(fontsize=7, loc="lower left")

    ax_xy.plot(dxy, rate[row], "o-", color="#2ca02c", label="simulated gripper, at the grasp height")
    ax_xy.axvspan(0, 5, color="#2ca02c", alpha=0.12, label="thesis: small x-y errors passively corrected (≤5 mm drawn)")
    if tol["xy_mm"] is not None:
        ax_xy.axvline(tol["xy_mm"], color="grey", ls=":", lw=1, label=f"x-y failure beyond {tol['xy_mm']:g} mm")
    ax_xy.set_xlabel("horizontal offset (mm)")
    ax_xy.set_ylim(-0.05, 1.05)
    ax_xy.set_title(f"x-y: holds to {reach('xy_mm', edge['dxy'])}", fontsize=9)
    ax_xy.legend(fontsize=7, loc="lower left")
    fig.suptitle(f"Chapter 6's grasp envelope (≥{tol['threshold']:.0%} success counts as holding); {record['thesis']}",
                 fontsize=9)  # fmt: skip
    fig.tight_layout()
    save_figure(fig, out_png, out_pdf)
    plt.close(fig)
