"""Chapter 7a's configuration: what the rules derive from ``config["ch7a"]`` and its cross-key checks."""

from __future__ import annotations

import copy
from collections.abc import Mapping

from reap.ch7a.tasks import SEQUENCE_FIGURE, TASKS
from reap.ch7a.tasks import task as task_of
from reap.core.mappings import deep_merge
from reap.core.nn.specs import network_spec_errors


def ch7a_tasks(config: Mapping) -> list[str]:
    return list(config["ch7a"]["tasks"])


def ch7a_pipelines(config: Mapping) -> list[str]:
    return list(config["ch7a"]["pipelines"])


def pipeline_model(entry: Mapping) -> dict:
    """A ``ch7a.pipelines`` entry's networks (encoder and head), without its training overrides."""
    return {part: copy.deepcopy(entry[part]) for part in ("encoder", "head")}


def ch7a_pipeline_spec(config: Mapping, pipeline: str) -> dict:
    """The JSON spec ``reap ch7a-train`` receives: the pipeline's networks, and the shared
    training settings with the pipeline's own ``train`` entries over them."""
    ch7a = config["ch7a"]
    entry = ch7a["pipelines"][pipeline]
    return {"model": pipeline_model(entry), "train": deep_merge(ch7a["train"], entry.get("train", {}))}


def ch7a_tune_spec(config: Mapping, pipeline: str) -> dict:
    """A trial's spec: the pipeline's, trained for ``tune.ch7a.trial_epochs`` (when set)."""
    spec = ch7a_pipeline_spec(config, pipeline)
    if config["tune"]["ch7a"]["trial_epochs"] is not None:
        spec["train"]["epochs"] = int(config["tune"]["ch7a"]["trial_epochs"])
    return spec


def ch7a_tune_settings(config: Mapping) -> dict:
    """What ``reap ch7a-tune --tune`` receives."""
    tune = config["tune"]
    return {
        "n_trials": tune["ch7a"]["n_trials"],
        "seed": tune["seed"],
        "pruner": tune["pruner"],
        "objective": tune["ch7a"]["objective"],
        "storage": tune["storage"],
        "batch": tune["batch"],
    }


def ch7a_tuned_pipelines(config: Mapping) -> list[str]:
    """Pipelines with a study on every task (named in tune.ch7a.space), when tuning is on."""
    if not config["tune"]["enabled"]:
        return []
    return [p for p in ch7a_pipelines(config) if p in config["tune"]["ch7a"]["space"]]


def ch7a_figure_stems(config: Mapping) -> list[str]:
    """Figs 7.6-7.8 of the configured tasks, then Fig 7.9."""
    return [task_of(t).figure for t in ch7a_tasks(config)] + [SEQUENCE_FIGURE]


def ch7a_figure_trace(config: Mapping, results: str, task_name: str) -> str:
    """The evaluation trace (episode 0) of the figures' RepL pipeline and seed on a task."""
    fig = config["ch7a"]["figure"]
    return f"{results}/ch7a/{task_name}/{fig['pipeline']}/seed{fig['seed']}/trace.npz"


def ch7a_expected_sha256(config: Mapping, task: str) -> str | None:
    return (config["ch7a"]["data"].get("expected_sha256") or {}).get(task)


def semantic_errors(config: Mapping) -> list[str]:
    """Chapter 7a's cross-key checks, which a JSON schema cannot express."""
    errors: list[str] = []
    ch7a = config.get("ch7a", {}) or {}
    data = ch7a.get("data", {}) or {}
    for task in data.get("expected_sha256") or {}:
        if task not in TASKS:
            errors.append(f"ch7a.data.expected_sha256.{task}: not a chapter-7a task ({', '.join(TASKS)})")
        elif task not in (ch7a.get("tasks") or []):
            errors.append(f"ch7a.data.expected_sha256.{task}: {task!r} is not in ch7a.tasks")
    for name, entry in (ch7a.get("pipelines") or {}).items():
        errors += network_spec_errors(f"ch7a.pipelines.{name}", entry)
    for name in ((config.get("tune") or {}).get("ch7a") or {}).get("space") or {}:
        if name not in (ch7a.get("pipelines") or {}):
            errors.append(f"tune.ch7a.space.{name}: not a pipeline of ch7a.pipelines")
    return errors + _figure_errors(config, ch7a)


def _figure_errors(config: Mapping, ch7a: Mapping) -> list[str]:
    """The figures draw a RepL pipeline's slots on a configured task, from a trained seed."""
    fig = ch7a.get("figure") or {}
    pipelines, errors = ch7a.get("pipelines") or {}, []
    if "pipeline" in fig:
        encoder = (pipelines.get(fig["pipeline"]) or {}).get("encoder") or {}
        if fig["pipeline"] not in pipelines:
            errors.append(f"ch7a.figure.pipeline: {fig['pipeline']!r} is not in ch7a.pipelines")
        elif encoder.get("type") != "repl":
            errors.append(f"ch7a.figure.pipeline: {fig['pipeline']!r} has no RepL encoder, so no slots to draw")
        elif "slot" in fig and fig["slot"] >= int(encoder.get("slots", 4)):
            errors.append(f"ch7a.figure.slot: {fig['slot']} but {fig['pipeline']} has {encoder.get('slots', 4)} slots")
    if "sequence_task" in fig and fig["sequence_task"] not in (ch7a.get("tasks") or []):
        errors.append(f"ch7a.figure.sequence_task: {fig['sequence_task']!r} is not in ch7a.tasks")
    if "seed" in fig and fig["seed"] not in (config.get("seeds") or []):
        errors.append(f"ch7a.figure.seed: {fig['seed']} is not in seeds")
    return errors
