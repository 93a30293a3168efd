"""Evaluation in rounds: scenes in blocks, one record per (model, round), merged into eval.json.

A chapter's evaluation scenes are a pure function of its evaluation seed and the scene's
index, shared by every variant and seed.  Round r is the block of scenes
r*K .. (r+1)*K - 1 (K = ``round_scenes``); every model runs the first ``fixed_rounds``
rounds (the chapter's ``trials``, as a fixed design would), and a later round only where a
finding of the thesis that involves the model is still open after the round before
(``decide_round``, run by the workflow's ``decide`` checkpoint after every round, up to
``max_rounds``).  A round never reruns because a later one was added, and a model's
eval.json merges the rounds it ran (``merge_round_records``): with K x rounds equal to a
single evaluation's trials it holds what that evaluation would have written.

Without an ``adaptive`` block a chapter runs one round of all its trials, the fixed
design, and its findings are read by the fixed-n tests of ``reap.core.stats``.  With it,
every comparison is read by the confidence sequence of ``reap.core.sequential``, valid
whatever round the comparison stops at.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from reap.core import sequential
from reap.core.io import atomic_write_text

ROUND_KEYS = ("round", "first_scene")  # what a round's record adds to an eval record


@dataclass(frozen=True)
class RoundPlan:
    """How a chapter's scenes are split: K scenes a round, the first ``fixed_rounds`` for every
    model, up to ``max_rounds`` where a finding stays open."""

    round_scenes: int
    fixed_rounds: int
    max_rounds: int
    alpha: float = sequential.ALPHA
    adaptive: bool = False

    @classmethod
    def from_eval(cls, eval_cfg: Mapping, trials_key: str) -> RoundPlan:
        """The plan of a chapter's ``eval`` block: ``eval[trials_key]`` scenes for every model, in
        rounds of ``eval.adaptive.round_scenes``, and rounds beyond them while a finding is open, up
        to ``max_rounds``; a cap at the scenes every model runs (or no block) is the fixed design.
        (``config_errors`` makes ``trials`` a multiple of ``round_scenes``.)"""
        trials = int(eval_cfg[trials_key])
        adaptive = eval_cfg.get("adaptive")
        if not adaptive:
            return cls(round_scenes=trials, fixed_rounds=1, max_rounds=1)
        k = int(adaptive["round_scenes"])
        fixed, cap = max(1, trials // k), int(adaptive["max_rounds"])
        return cls(
            round_scenes=k,
            fixed_rounds=fixed,
            max_rounds=cap,
            alpha=float(adaptive.get("alpha", sequential.ALPHA)),
            adaptive=cap > fixed,  # a cap at the fixed rounds is a fixed design, read by fixed-n tests
        )

    def first_scene(self, round_index: int) -> int:
        return int(round_index) * self.round_scenes

    def decided_after(self, round_index: int) -> bool:
        """Whether the ``decide`` checkpoint runs after this round (the fixed rounds run for
        every model whatever the findings say, so deciding starts after the last of them)."""
        return self.adaptive and self.fixed_rounds - 1 <= round_index < self.max_rounds - 1

    def as_dict(self) -> dict:
        return asdict(self)


def config_errors(chapter: str, eval_cfg: Mapping, trials_key: str) -> list[str]:
    """What is wrong with a chapter's ``eval.adaptive`` block, each naming the key."""
    adaptive = eval_cfg.get("adaptive")
    if not adaptive:
        return []
    where = f"{chapter}.eval.adaptive"
    errors = []
    k, cap, trials = adaptive.get("round_scenes"), adaptive.get("max_rounds"), eval_cfg.get(trials_key)
    if isinstance(k, int) and isinstance(trials, int) and k > 0 and trials % k:
        errors.append(
            f"{where}.round_scenes: {chapter}.eval.{trials_key} ({trials}) must be a multiple of it ({k}), "
            "so that the rounds every model runs are whole rounds"
        )
    if isinstance(k, int) and isinstance(cap, int) and isinstance(trials, int) and k > 0 and cap * k < trials:
        errors.append(
            f"{where}.max_rounds: {cap} rounds of {k} scenes are fewer than {chapter}.eval.{trials_key} ({trials})"
        )
    return errors


# ---------------------------------------------------------------- merging -------------


def round_fields(round_index: int, first_scene: int, plan: Mapping | None) -> dict:
    """What a round's record says of its place: its index, its first scene, the plan it is part of."""
    return {"round": int(round_index), "first_scene": int(first_scene), "round_plan": dict(plan) if plan else None}


def episodes_summary(record: Mapping) -> dict:
    """The aggregates of a record whose only per-episode outcome is ``successes`` (chapters 4
    and 7a): the episodes and their success rate, for a round's record or the rounds' merged."""
    return {"episodes": len(record["successes"]), "success_rate": float(np.mean(record["successes"]))}


@dataclass(frozen=True)
class RoundMerge:
    """How one chapter's round records merge (the arguments of ``merge_round_records``)."""

    per_scene: tuple[str, ...]
    summarise: Callable[[dict], dict]
    volatile: tuple[str, ...] = ()

    def merge(self, records: Sequence[Mapping], source: str = "") -> dict:
        return merge_round_records(
            records, per_scene=self.per_scene, summarise=self.summarise, volatile=self.volatile, source=source
        )


def merge_round_records(
    records: Sequence[Mapping],
    *,
    per_scene: Sequence[str],
    summarise: Callable[[dict], dict],
    volatile: Iterable[str] = (),
    source: str = "",
) -> dict:
    """One eval record from a model's round records, in round order.

    ``per_scene`` keys are concatenated (one entry per scene); ``summarise(merged)`` recomputes
    the aggregates from them (success rate, per-mock-up counts, ...); every other key must be
    the same in every round, but for ``volatile`` ones (timings, provenance), which are taken
    from round 0 and listed per round under ``rounds``.  The rounds must be consecutive from 0.
    """
    if not records:
        raise ValueError(f"{source}: no round to merge")
    ordered = sorted(records, key=lambda r: int(r["round"]))
    expected_first = 0
    for index, record in enumerate(ordered):
        if int(record["round"]) != index or int(record["first_scene"]) != expected_first:
            raise ValueError(
                f"{source}: rounds must be consecutive from scene 0; round {record['round']} starts at scene "
                f"{record['first_scene']}, expected round {index} at scene {expected_first}"
            )
        expected_first += len(record[per_scene[0]])
    ordered = [{k: v for k, v in r.items() if not k.startswith("_")} for r in ordered]  # a loader's _path
    first = ordered[0]
    # keys each round has its own value of: the scenes' own, the aggregates over them, timings
    own = set(per_scene) | set(summarise(dict(first))) | set(volatile) | set(ROUND_KEYS)
    for record in ordered[1:]:
        for key in (set(first) | set(record)) - own:
            if first.get(key) != record.get(key):
                raise ValueError(
                    f"{source}: round {record['round']} has another {key!r} than round 0 "
                    f"({record.get(key)!r} against {first.get(key)!r}); a model's rounds must share their settings"
                )
    merged = {k: v for k, v in first.items() if k not in ROUND_KEYS}
    for key in per_scene:
        merged[key] = [item for record in ordered for item in record[key]]
    merged.update(summarise(merged))
    merged["rounds"] = [
        {"round": int(r["round"]), "first_scene": int(r["first_scene"]), "scenes": len(r[per_scene[0]]),
         **{k: r[k] for k in sorted(set(volatile)) if k in r}}
        for r in ordered
    ]  # fmt: skip
    return merged


# ---------------------------------------------------------------- deciding ------------


def finding_variants(finding) -> tuple[str, ...]:
    """The variants a paired finding compares (none for a failure-cause share)."""
    if hasattr(finding, "better"):
        return (finding.better, finding.worse)
    if hasattr(finding, "reference"):
        return (finding.variant, finding.reference)
    return ()


def _scene_differences(first: Mapping[int, Sequence], second: Mapping[int, Sequence]):
    """Per-scene mean over the shared seeds of success(first) - success(second), on the scenes
    both ran (a prefix: rounds run in order)."""
    seeds = sorted(set(first) & set(second))
    if not seeds:
        return np.zeros(0)
    n = min(len(d[s]) for d in (first, second) for s in seeds)
    a = np.array([[int(bool(x)) for x in first[s][:n]] for s in seeds], float)
    b = np.array([[int(bool(x)) for x in second[s][:n]] for s in seeds], float)
    return (a - b).mean(axis=0)


def sequential_reading(finding, successes: Mapping[str, Mapping[int, Sequence]], plan: RoundPlan) -> dict:
    """A paired finding read by the confidence sequence on the scenes both of its variants ran,
    at round ends only (``decided_at`` is rounded up to a whole round)."""
    first, second = finding_variants(finding)
    margin = float(getattr(finding, "margin", 0.0))
    thesis = getattr(finding, "thesis_better", None)
    thesis_effect = (thesis - finding.thesis_worse) if thesis is not None else None
    d = _scene_differences(successes.get(first, {}), successes.get(second, {}))
    whole = (d.size // plan.round_scenes) * plan.round_scenes  # the scenes of complete rounds
    reading = sequential.sequential_verdict(d[:whole], margin=margin, thesis_effect=thesis_effect, alpha=plan.alpha)
    if reading["decided_at"] is not None:
        reading["decided_at"] = int(math.ceil(reading["decided_at"] / plan.round_scenes) * plan.round_scenes)
    reading["decided"] = reading["verdict"] != "unresolved" or reading["effect_excluded"]
    reading["rounds"] = whole // plan.round_scenes
    return reading


def decide_round(
    findings: Sequence,
    successes: Mapping[str, Mapping[int, Sequence]],
    plan: RoundPlan,
    round_index: int,
    previous: Mapping | None = None,
) -> dict:
    """After round ``round_index``: each paired finding's reading, and the variants whose open
    findings need round ``round_index + 1`` (none at the cap).  A finding decided at an earlier
    round stays as it was decided (``previous``, the last round's decision): it is not reopened,
    and its variants run on only where another finding still needs them."""
    earlier = dict((previous or {}).get("findings", {}))
    readings: dict[str, dict] = {}
    for finding in findings:
        pair = finding_variants(finding)
        if not pair or not all(v in successes for v in pair):  # a failure-cause share; a variant not built
            continue
        if earlier.get(finding.id, {}).get("decided"):
            readings[finding.id] = dict(earlier[finding.id])
            continue
        readings[finding.id] = {
            **sequential_reading(finding, successes, plan),
            "variants": list(finding_variants(finding)),
            "round": int(round_index),
        }
    open_ids = sorted(i for i, r in readings.items() if not r["decided"])
    last = round_index + 1 >= plan.max_rounds
    following = sorted({v for i in open_ids for v in readings[i]["variants"]}) if not last else []
    return {
        "round": int(round_index),
        "plan": plan.as_dict(),
        "findings": readings,
        "open": open_ids,
        "cap_reached": bool(last and open_ids),
        "next_round": None if not following else int(round_index) + 1,
        "next_variants": following,
    }


def write_decision(path: str | os.PathLike, decision: Mapping) -> None:
    atomic_write_text(path, json.dumps(decision, indent=2, sort_keys=True))


def read_decision(path: str | os.PathLike) -> dict:
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as error:
        raise ValueError(f"{path}: not a readable round decision ({error})") from error


def read_round_records(paths: Iterable[str | os.PathLike]) -> list[dict]:
    """Round records, each with its ``_path``; a file that is not one names itself."""
    records = []
    for path in paths:
        try:
            record = json.loads(Path(path).read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as error:
            raise ValueError(f"{path}: not a readable evaluation round ({error})") from error
        missing = [k for k in ("variant", "seed", "successes", *ROUND_KEYS) if k not in record]
        if missing:
            raise ValueError(f"{path}: not an evaluation round (no {', '.join(missing)})")
        records.append({**record, "_path": str(path)})
    return records


def successes_by_variant(records: Iterable[Mapping]) -> dict[str, dict[int, list]]:
    """{variant: {seed: successes of its rounds, in round order}}; a round missing between two
    others is an error (rounds are prefixes of the scenes)."""
    grouped: dict[tuple[str, int], list[Mapping]] = {}
    for record in records:
        grouped.setdefault((str(record["variant"]), int(record["seed"])), []).append(record)
    out: dict[str, dict[int, list]] = {}
    for (variant, seed), rounds in grouped.items():
        rounds = sorted(rounds, key=lambda r: int(r["round"]))
        if [int(r["round"]) for r in rounds] != list(range(len(rounds))):
            raise ValueError(f"{variant} seed {seed}: rounds {[r['round'] for r in rounds]} are not 0, 1, ...")
        out.setdefault(variant, {})[seed] = [int(x) for r in rounds for x in r["successes"]]
    return out
