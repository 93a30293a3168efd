"""Chapter 7b's configuration: what the rules derive from ``config["ch7b"]`` and its cross-key checks.

A run of chapter 7b is a (pipeline, goal mode) pair: each entry of ``ch7b.pipelines``
lists the goal modes it is trained with (``modes``), and each pair trains three seeds.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping

from reap.core.mappings import deep_merge
from reap.core.nn.specs import network_spec_errors
from reap.core.seeding import derived_seed

MODEL_KEYS = ("encoder", "head", "frames", "proprio")
SLOT_FIGURE_MODES = ("drawn", "coords")  # Figs 7.10-7.11's rows, top to bottom as in the thesis


def ch7b_runs(config: Mapping) -> list[tuple[str, str]]:
    """Every (pipeline, goal mode) of Tables 7.2 and 7.3 the config asks for."""
    return [(name, mode) for name, entry in config["ch7b"]["pipelines"].items() for mode in entry["modes"]]


def ch7b_pipeline_spec(config: Mapping, pipeline: str, mode: str) -> dict:
    """The JSON spec ``reap ch7b-train`` receives: the networks, the goal, the training settings."""
    ch7b = config["ch7b"]
    entry = ch7b["pipelines"][pipeline]
    model = {k: copy.deepcopy(entry[k]) for k in MODEL_KEYS if k in entry}
    model["goal"] = {"mode": mode, **ch7b["goal"]}
    return {"model": model, "train": deep_merge(ch7b["train"], entry.get("train", {}))}


def ch7b_slot_figure_runs(config: Mapping, results: str) -> list[tuple[str, str]]:
    """[(goal mode, trial-0 trace)] that Figs 7.10-7.11 draw: the figure's RepL pipeline and
    seed in each of its goal modes among pixel drawn and pixel coordinates."""
    fig = config["ch7b"]["figure"]
    modes = config["ch7b"]["pipelines"][fig["pipeline"]]["modes"]
    return [
        (mode, f"{results}/ch7b/{fig['pipeline']}/{mode}/seed{fig['seed']}/trace.npz")
        for mode in SLOT_FIGURE_MODES
        if mode in modes
    ]


def ch7b_scene(config: Mapping) -> dict:
    return dict(config["ch7b"]["scene"])


def ch7b_tracker(config: Mapping) -> dict:
    """TrackerConfig's fields (the tracker's rate is the evaluation's, not the tracker's own)."""
    return {k: v for k, v in config["ch7b"]["tracker"].items() if k != "rate_hz"}


def ch7b_shard_seed(config: Mapping, shard: int) -> int:
    """Seed of one demonstration shard, independent of every other shard and chapter."""
    return derived_seed(int(config["ch7b"]["data"]["seed"]), 0x7B, int(shard))


def semantic_errors(config: Mapping) -> list[str]:
    """Chapter 7b's cross-key checks, which a JSON schema cannot express."""
    ch7b = config.get("ch7b", {}) or {}
    errors = []
    for name, entry in (ch7b.get("pipelines") or {}).items():
        modes = (entry or {}).get("modes") or []
        if len(set(modes)) != len(modes):
            errors.append(f"ch7b.pipelines.{name}.modes: a goal mode is listed twice")
        errors += network_spec_errors(f"ch7b.pipelines.{name}", entry)
    data = ch7b.get("data") or {}
    if "demos" in data and "shards" in data and data["shards"] > data["demos"]:
        errors.append(f"ch7b.data.shards: {data['shards']} shards for {data['demos']} demonstrations")
    scene = ch7b.get("scene") or {}
    distance = scene.get("neighbour_distance") or [0, 0]
    if "min_spacing" in scene and len(distance) == 2 and scene["min_spacing"] > distance[1]:
        errors.append("ch7b.scene.min_spacing: larger than the largest neighbour_distance, no neighbour fits")
    tracker = ch7b.get("tracker") or {}
    if "rate_hz" in tracker and tracker["rate_hz"] % 3:
        errors.append(f"ch7b.tracker.rate_hz: {tracker['rate_hz']} is not a multiple of the 3 Hz control rate")
    return errors + _figure_errors(config, ch7b)


def _figure_errors(config: Mapping, ch7b: Mapping) -> list[str]:
    """Figs 7.10-7.11 draw a RepL pipeline's slots in its drawn and coords modes, from a trained seed."""
    fig, pipelines, errors = ch7b.get("figure") or {}, ch7b.get("pipelines") or {}, []
    if "pipeline" in fig:
        entry = pipelines.get(fig["pipeline"])
        encoder = (entry or {}).get("encoder") or {}
        if entry is None:
            errors.append(f"ch7b.figure.pipeline: {fig['pipeline']!r} is not in ch7b.pipelines")
        elif encoder.get("type") != "repl":
            errors.append(f"ch7b.figure.pipeline: {fig['pipeline']!r} has no RepL encoder, so no slots to draw")
        elif not set(SLOT_FIGURE_MODES) & set(entry.get("modes") or []):
            errors.append(
                f"ch7b.figure.pipeline: {fig['pipeline']!r} is trained with neither goal mode drawn nor coords"
            )
        elif "slot" in fig and fig["slot"] >= int(encoder.get("slots", 4)):
            errors.append(f"ch7b.figure.slot: {fig['slot']} but {fig['pipeline']} has {encoder.get('slots', 4)} slots")
    if "seed" in fig and fig["seed"] not in (config.get("seeds") or []):
        errors.append(f"ch7b.figure.seed: {fig['seed']} is not in seeds")
    return errors
