"""Why a chapter-6 servoing model fails: its height error where the descent goes, offline and closed loop.

A learned model that picks no more often than going straight down is diagnosed here
before anything is changed.  For one trained model (`diagnose_model`):

* **Offline, held-out spirals.**  The model's prediction on every window of the pairs
  its training held out (the run's own split, `reap.ch6.train.held_out`), both directions (rising, as
  recorded, and reversed: descending, as servoing sees it), binned by the true height of
  the gripper above the grasp point (`HEIGHT_BINS_MM`).  Per bin: the signed z error
  (prediction - truth, mm; negative = the model puts the target lower than it is, so the
  gripper goes too low), its absolute value and the x-y error.
* **What the prediction rests on.**  On the descending held-out windows: how much the
  predicted target z moves when every z reading of the window is raised by 10 mm (a model
  that reads the z slide as it should moves its target 10 mm down: -10), and the errors
  when the windows' images are shuffled among them (what the image contributes).
  For the LSTM models also the spread (std over held-out frames, mean over gate units)
  of what the image codes and the z reading each add to the LSTM's gate pre-activations:
  a z term far below the codes' cannot move gates the codes hold saturated.
* **The z reading alone.**  The least-squares line target_z = a + b * z fitted on the
  training spirals, scored on the same held-out bins: how much of the height the z
  reading determines without the image (the grasp height varies with the cap, 30-50 mm).
* **Closed loop.**  The states the servo loop visited in the evaluation (`visited.npz`,
  written by reap.ch6.evaluate), binned the same way, including below the grasp point
  (negative heights), where the spirals never go.  Below the grasp the model should say
  "up" (a positive target z); `below_grasp` counts the steps where it said "further down".
  Per trial: the lowest height reached, whether the 1 mm rule fired and at what true error.
* **Coverage.**  The height range of the training labels: what the model was shown.

Output: diagnosis.json (documented in `diagnose_model`), and `make_diagnosis_figure`
draws the signed z error against height for every approach, offline and closed loop.
"""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import torch

from reap.ch6.dataset import PairBatches, load_pairs
from reap.ch6.models.builder import load_checkpoint, model_from_checkpoint
from reap.ch6.train import held_out
from reap.core.figures import save_figure

# Height of the TCP above the grasp point, mm: below it (negative) the spirals never go.
HEIGHT_BINS_MM = (-20.0, -5.0, -1.0, 1.0, 3.0, 6.0, 10.0, 20.0, 40.0, 80.0, 140.0)
BELOW_GRASP_MM = 1.0  # a state counts as below the grasp point this far under it (the bins' edge)


def _bin_rows(height_mm: np.ndarray, pred: np.ndarray, true: np.ndarray) -> list[dict]:
    """Per height bin: n, signed and absolute z error and x-y error (mm)."""
    rows = []
    err = (pred - true) * 1e3
    for lo, hi in zip(HEIGHT_BINS_MM[:-1], HEIGHT_BINS_MM[1:]):
        m = (height_mm >= lo) & (height_mm < hi)
        n = int(m.sum())
        row = {"height_mm": [lo, hi], "n": n}
        if n:
            row.update(
                {
                    "z_error_mm": float(err[m, 2].mean()),
                    "abs_z_error_mm": float(np.abs(err[m, 2]).mean()),
                    "xy_error_mm": float(np.hypot(err[m, 0], err[m, 1]).mean()),
                }
            )
        rows.append(row)
    return rows


Z_PROBE = 0.010  # m: the z reading's shift of the sensitivity check
_SHUFFLE_SEED = 0x6D1A


@torch.no_grad()
def _predict_windows(
    model, batches: PairBatches, reverse: bool, batch_size: int = 256, z_shift: float = 0.0, order=None
) -> np.ndarray:
    """Predictions on every window; `order` takes each window's images from another window."""
    out = []
    for i in range(0, len(batches), batch_size):
        rows = np.arange(i, min(i + batch_size, len(batches)))
        b = batches.batch(rows, np.full(len(rows), reverse))
        images = b["images"] if order is None else batches.batch(order[rows], np.full(len(rows), reverse))["images"]
        out.append(model.predict_batch(images, b["z"] + z_shift).double().numpy())
    return np.concatenate(out) if out else np.zeros((0, 3))


@torch.no_grad()
def lstm_input_spread(model, batches: PairBatches, limit: int = 512) -> dict | None:
    """What the codes and the z reading add to the first LSTM layer's gate pre-activations:
    the std over frames, averaged over the gates (None for a model without an LSTM)."""
    decoder = getattr(model, "decoder", None)
    if decoder is None or not hasattr(decoder, "lstms"):
        return None
    rows = np.arange(min(limit, len(batches)))
    b = batches.batch(rows)
    frames = b["images"][:, -1]
    codes = model.quantise(frames)[0].flatten(1)
    z = model.z_input(b["z"][:, -1]).reshape(-1, 1)
    weight = decoder.lstms[0].weight_ih_l0
    return {
        "image_codes": float((codes @ weight[:, :-1].T).std(0).mean()),
        "z_reading": float((z @ weight[:, -1:].T).std(0).mean()),
    }


def reliance(model, batches: PairBatches, true: np.ndarray, base: np.ndarray) -> dict:
    """The z-reading sensitivity (mm of predicted z per +10 mm of reading; ideal -10) and the
    mean z and x-y errors (mm) with the true images and with the images shuffled; `base` is
    the model's prediction on the descending windows as they are."""
    shifted = _predict_windows(model, batches, True, z_shift=Z_PROBE)
    order = np.random.default_rng(_SHUFFLE_SEED).permutation(len(batches))
    shuffled = _predict_windows(model, batches, True, order=order)

    def errors(pred):
        e = (pred - true) * 1e3
        return float(np.abs(e[:, 2]).mean()), float(np.hypot(e[:, 0], e[:, 1]).mean())

    (z_true, xy_true), (z_shuf, xy_shuf) = errors(base), errors(shuffled)
    return {
        "lstm_input_spread": lstm_input_spread(model, batches),
        "z_reading_mm_per_10mm": float((shifted - base)[:, 2].mean() * 1e3 * (0.010 / Z_PROBE)),
        "abs_z_error_mm": z_true,
        "xy_error_mm": xy_true,
        "abs_z_error_mm_images_shuffled": z_shuf,
        "xy_error_mm_images_shuffled": xy_shuf,
    }


def z_reading_fit(z: np.ndarray, target_z: np.ndarray) -> tuple[float, float]:
    """(a, b) of the least-squares line target_z = a + b z."""
    b, a = np.polyfit(np.asarray(z, np.float64), np.asarray(target_z, np.float64), 1)
    return float(a), float(b)


def offline_diagnosis(model, data: dict, segment: np.ndarray, val: np.ndarray) -> dict:
    """The held-out pairs' bins (both directions), the z-reading line's bins and coverage;
    `segment` and `val` are the training run's split (`reap.ch6.train.held_out`)."""
    rows = np.flatnonzero(val)
    batches = PairBatches(data, rows, segment, model.history)
    true = data["targets"][rows].astype(np.float64)
    height = -true[:, 2] * 1e3
    directions = {"rising": False, "descending": True}
    predictions = {name: _predict_windows(model, batches, reverse) for name, reverse in directions.items()}
    out = {name: _bin_rows(height, pred, true) for name, pred in predictions.items()}
    train = ~val
    a, b = z_reading_fit(data["z"][train], data["targets"][train, 2])
    z_only = np.zeros_like(true)
    z_only[:, 2] = a + b * data["z"][rows]
    out["z_reading_only"] = {"a": a, "b": b, "bins": _bin_rows(height, z_only, true)}
    out["reliance"] = reliance(model, batches, true, predictions["descending"]) if len(rows) else None
    train_height = -data["targets"][train, 2] * 1e3
    out["coverage_mm"] = {"min": float(train_height.min()), "max": float(train_height.max())}
    out["n_windows"] = int(len(rows))
    return out


def closed_loop_diagnosis(visited: dict) -> dict:
    """The visited states' bins, the steps below the grasp point and each trial's descent."""
    pred, true = np.asarray(visited["prediction"]), np.asarray(visited["target_rel"])
    height = -true[:, 2] * 1e3
    below = height < -BELOW_GRASP_MM
    trials = []
    for k, index in enumerate(np.asarray(visited["trial_index"])):
        m = np.asarray(visited["trial"]) == index
        h, p, t, low = height[m], pred[m], true[m], below[m]
        trials.append(
            {
                "index": int(index),
                "success": bool(visited["trial_success"][k]),
                "stopped": bool(visited["trial_stopped"][k]),
                "steps": int(m.sum()),
                "lowest_height_mm": float(h.min()),
                "final_height_mm": float(h[-1]),
                "final_xy_error_mm": float(np.hypot(t[-1, 0], t[-1, 1]) * 1e3),
                "final_predicted_z_mm": float(p[-1, 2] * 1e3),
                "first_step_below_grasp": int(np.argmax(low)) if low.any() else None,
            }
        )
    return {
        "bins": _bin_rows(height, pred, true),
        "below_grasp": {
            "steps": int(below.sum()),
            "steps_predicting_down": int((below & (pred[:, 2] < 0)).sum()),
            "trials_reaching": int(sum(t["first_step_below_grasp"] is not None for t in trials)),
        },
        "trials": trials,
        "stopped_by_rule": int(sum(t["stopped"] for t in trials)),
    }


def diagnose_model(model_path, shard_paths, visited_path=None) -> dict:
    """diagnosis.json: variant, seed, offline {rising, descending, z_reading_only {a, b,
    bins}, coverage_mm, n_windows}, closed_loop {bins, below_grasp {steps,
    steps_predicting_down, trials_reaching}, trials [...], stopped_by_rule} (given
    visited.npz), the spec's z_scale and target_scale, and the bins' edges (mm)."""
    checkpoint = load_checkpoint(model_path)
    model = model_from_checkpoint(checkpoint)  # in eval mode
    metrics = json.loads(Path(model_path).with_name("train_metrics.json").read_text())
    data = load_pairs(shard_paths)
    segment, val = held_out(data, metrics["spec"]["train"]["val_fraction"], metrics["seed"])
    out = {
        "variant": metrics["variant"],
        "seed": int(metrics["seed"]),
        "model": str(model_path),
        "height_bins_mm": list(HEIGHT_BINS_MM),
        "z_scale": model.z_scale,
        "target_scale": model.target_scale,
        "offline": offline_diagnosis(model, data, segment, val),
    }
    if visited_path is not None:
        with np.load(visited_path) as v:
            out["closed_loop"] = closed_loop_diagnosis({k: v[k] for k in v.files})
    return out


def make_diagnosis_figure(records: list[dict], out_png, out_pdf) -> None:
    """The signed z error against the height above the grasp point, one panel per approach:
    held-out spirals (descending windows), the z reading alone and the closed loop."""
    n = len(records)
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 3.6), squeeze=False, sharey=True)
    edges = np.asarray(HEIGHT_BINS_MM)
    centres = (edges[:-1] + edges[1:]) / 2

    def curve(ax, bins, label, style):
        y = np.array([b.get("z_error_mm", np.nan) for b in bins])
        ax.plot(centres, y, style, label=label)

    for ax, rec in zip(axes[0], records):
        off = rec["offline"]
        curve(ax, off["descending"], "held-out spirals", "o-")
        curve(ax, off["z_reading_only"]["bins"], "z reading alone", "s--")
        if "closed_loop" in rec:
            curve(ax, rec["closed_loop"]["bins"], "closed loop (visited)", "^-")
        ax.axhline(0.0, color="k", lw=0.8)
        ax.axvline(off["coverage_mm"]["min"], color="grey", ls=":", label="lowest training label")
        ax.set_xscale("symlog", linthresh=5.0)
        ticks = [-10, 0, 5, 10, 30, 100]
        ax.set_xticks(ticks, [str(t) for t in ticks])
        ax.minorticks_off()
        ax.set_xlabel("gripper height above the grasp point (mm)")
        title = f"{rec['variant']} seed {rec['seed']}"
        if off.get("reliance"):
            title += f"\nz reading +10 mm -> target z {off['reliance']['z_reading_mm_per_10mm']:+.1f} mm (ideal -10)"
        ax.set_title(title, fontsize=9)
    axes[0][0].set_ylabel("z error, predicted - true (mm)\n< 0: drives the gripper lower")
    axes[0][0].legend(fontsize=7)
    fig.suptitle("Chapter 6: where the height prediction goes wrong")
    fig.tight_layout()
    save_figure(fig, out_png, out_pdf)
    plt.close(fig)
