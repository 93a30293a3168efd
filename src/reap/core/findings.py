"""The thesis's findings, each tested on the reproduced evaluations: results/findings.{json,md}.

A finding is a claim of the thesis that one variant does better than another, that one
costs at most a margin of success against another (non-inferiority), or that failures are
mostly of one kind.  Each is tested on the per-scene outcomes that evaluation recorded,
indexed by (seed, scene) with the scenes shared by every seed and variant (see
``reap.core.stats`` for the test, the interval and why), and given a verdict:

* ``holds``: the 95 % interval of the reproduced effect lies on the thesis's side of zero
  (of minus the margin, for a non-inferiority claim) **and** the test agrees at 0.05 **and**
  at least ``stats.MIN_INFORMATIVE_SCENES`` scenes carry evidence;
* ``reversed``: the same on the other side;
* ``unresolved``: anything less (``n_needed`` says how many scenes per seed the test needs to
  detect the thesis's effect at 80 % power, never fewer than were run when unresolved, and
  "more than N" where the run measured no spread to estimate it from);
* ``not_run``: the variants are not part of the run.

Two evaluations are only compared on the same scenes: their scene identity (the recorded
scene or initial-state hashes, else the evaluation seed and per-trial scene ids) must agree,
or the findings stop and name both files.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from reap.core import sequential, stats
from reap.core.io import atomic_write_text
from reap.core.tables import format_number, load_eval

PAIRED_TEST = stats.TEST_NAME
NON_INFERIORITY_TEST = (
    "one-sided paired t test over scenes of (difference + margin), its spread at least the null boundary's "
    "(scipy.stats.t; Nam 1997, Tango 1998)"
)
SHARE_TEST = (
    "sign-flip test over scenes of (failures of the cause - other failures); 95% interval: bootstrap over "
    "scenes, a scene's failures over every seed kept together"
)
BOOTSTRAP_SEED = 0
VERDICTS = ("holds", "reversed", "unresolved", "not_run")


@dataclass(frozen=True)
class Comparison:
    """The thesis: ``better`` succeeds more often than ``worse`` (success rates as fractions)."""

    id: str
    chapter: str
    table: str
    claim: str
    better: str
    worse: str
    thesis_better: float
    thesis_worse: float


@dataclass(frozen=True)
class Within:
    """The thesis: ``variant`` succeeds at most ``margin`` less often than ``reference`` (fractions)."""

    id: str
    chapter: str
    table: str
    claim: str
    variant: str
    reference: str
    margin: float
    thesis_variant: float
    thesis_reference: float


@dataclass(frozen=True)
class MostFailures:
    """The thesis: most failures of ``variants`` have the cause ``cause`` (share > 1/2)."""

    id: str
    chapter: str
    table: str
    claim: str
    variants: tuple[str, ...]
    cause: str


Finding = Comparison | Within | MostFailures


def _chapter_of(path: str | os.PathLike, record: Mapping) -> str:
    for part in Path(path).parts:
        if re.fullmatch(r"ch\d+[a-z]?", part):  # ch4 ... ch7a
            return part
    return str(record.get("chapter", ""))


# What fixes an evaluation's scenes, strongest first: the per-scene hashes, the per-episode
# initial-state hashes, else the seed they are drawn from and the per-trial scene ids.
_SCENE_KEYS = ("scene_sha256", "initial_state_sha256", "eval_seed", "episode_seed", "mockup_ids", "scenes")


def scene_identity(record: Mapping, scenes: int | None = None) -> str:
    """A digest of what the record says fixed its first ``scenes`` scenes (default: all it ran).

    Per-scene fields (lists, one entry a scene) are cut to those scenes, so two models that
    ran different numbers of rounds (reap.core.rounds) compare on the rounds both ran."""
    n = len(record["successes"]) if scenes is None else int(scenes)
    per_scene = lambda v: v[:n] if isinstance(v, list) else v  # noqa: E731
    fields = {k: per_scene(record[k]) for k in _SCENE_KEYS if record.get(k) is not None}
    fields["trials"] = n
    return hashlib.sha256(json.dumps(fields, sort_keys=True, default=str).encode()).hexdigest()[:16]


def load_outcomes(eval_paths: Iterable[str | os.PathLike]) -> dict[tuple[str, str], dict[int, dict]]:
    """{(chapter, variant): {seed: eval record}} from eval.json files (each record keeps its ``_path``)."""
    out: dict[tuple[str, str], dict[int, dict]] = {}
    for path in eval_paths:
        record = dict(load_eval(path, ("variant", "seed", "successes")), _path=str(path))
        key = (_chapter_of(path, record), str(record["variant"]))
        seed = int(record["seed"])
        if seed in out.setdefault(key, {}):
            raise ValueError(f"{path}: a second eval.json for {key[1]} seed {seed}")
        out[key][seed] = record
    return out


def check_same_scenes(*groups: Mapping[int, Mapping], scenes: int | None = None) -> None:
    """Every record of every group was rolled out on the same scenes (the first ``scenes`` of
    each, if given), or a ValueError names two files that differ."""
    records = [r for g in groups for _, r in sorted(g.items())]
    first = records[0]
    for other in records[1:]:
        if scene_identity(other, scenes) != scene_identity(first, scenes):
            raise ValueError(
                f"{first.get('_path', first['variant'])} and {other.get('_path', other['variant'])} were not "
                "evaluated on the same scenes (their scene or initial-state hashes, or evaluation seeds, differ)"
            )


def _base(finding: Finding) -> dict:
    return {"id": finding.id, "chapter": finding.chapter, "table": finding.table, "claim": finding.claim}


def _not_run(finding: Finding, why: str, test: str = "") -> dict:
    return {
        **_base(finding),
        "verdict": "not_run",
        "effect": None,
        "thesis_effect": None,
        "ci_low": None,
        "ci_high": None,
        "p_value": None,
        "n": 0,
        "n_seeds": 0,
        "n_scenes": 0,
        "n_needed": None,
        "n_needed_text": "",
        "test": test,
        "interval": "",
        "note": why,
    }


def _data_sources(*groups: Mapping[int, Mapping]) -> dict:
    """``data_source``: what the compared runs were trained on, where their records say (chapter 7a)."""
    sources = {json.dumps(r["data_source"], sort_keys=True) for g in groups for r in g.values() if r.get("data_source")}
    if not sources:
        return {}
    decoded = [json.loads(x) for x in sorted(sources)]
    return {"data_source": decoded[0] if len(decoded) == 1 else decoded}


def _needed(comparison: Mapping, thesis_effect: float, margin: float, verdict: str) -> tuple[int | None, str]:
    """Scenes per seed the test needs for the thesis's effect at 80 % power, and how to read it."""
    scenes = comparison["scenes"]
    needed = stats.scenes_needed(
        comparison["scene_differences"], thesis_effect, margin=margin, floor_sd=comparison["floor_sd"]
    )
    if verdict != "unresolved":
        return needed, "" if needed is None else str(needed)
    if needed is None:  # no spread measured (or no effect to detect): it cannot be estimated
        return None, f"more than {scenes}"
    needed = max(needed, scenes + 1)  # what was run did not resolve it
    return needed, str(needed)


def round_plan_of(*groups: Mapping[int, Mapping]):
    """The round plan the records were evaluated under (reap.core.rounds), None for records that
    carry none (a single fixed evaluation); the records of one comparison must share it."""
    from reap.core.rounds import RoundPlan

    plans = {json.dumps(r.get("round_plan"), sort_keys=True) for g in groups for r in g.values()}
    if len(plans) > 1:
        raise ValueError(f"records evaluated under different round plans: {sorted(plans)}")
    plan = json.loads(plans.pop())
    return RoundPlan(**plan) if plan else None


def _prefix(group: Mapping[int, Mapping], scenes: int) -> dict[int, list]:
    return {s: list(r["successes"])[:scenes] for s, r in group.items()}


def _paired(finding, first: str, second: str, thesis: tuple[float, float], outcomes: Mapping, margin: float = 0.0):
    """The paired comparison success(first) - success(second); its verdict against -margin.

    Evaluated in rounds with an adaptive plan, the verdict is the confidence sequence's
    (reap.core.sequential), on the scenes both variants ran: valid whatever round the
    comparison stopped at.  Otherwise (a fixed design) it is the fixed-n test's and interval's.
    """
    one, two = outcomes.get((finding.chapter, first)), outcomes.get((finding.chapter, second))
    missing = [v for v, o in ((first, one), (second, two)) if not o]
    test = NON_INFERIORITY_TEST if margin else PAIRED_TEST
    if missing:
        return _not_run(finding, f"not evaluated: {', '.join(missing)}", test)
    plan = round_plan_of(one, two)
    sequential_design = plan is not None and plan.adaptive
    scenes = min(len(r["successes"]) for g in (one, two) for r in g.values())
    check_same_scenes(one, two, scenes=scenes)
    pair = stats.paired_comparison(_prefix(one, scenes), _prefix(two, scenes), margin=margin, seed=BOOTSTRAP_SEED)
    a_rate = float(np.mean([_prefix(one, scenes)[s] for s in pair["seeds"]]))
    b_rate = float(np.mean([_prefix(two, scenes)[s] for s in pair["seeds"]]))
    thesis_effect = thesis[0] - thesis[1]
    design = {"design": "fixed", "decided_after_scenes": scenes}
    if sequential_design:
        from reap.core.rounds import sequential_reading

        reading = sequential_reading(finding, {first: _prefix(one, scenes), second: _prefix(two, scenes)}, plan)
        verdict, low, high = reading["verdict"], reading["cs_low"], reading["cs_high"]
        design = {
            "design": "sequential",
            "decided_after_scenes": reading["decided_at"],
            "rounds": reading["rounds"],
            "round_scenes": plan.round_scenes,
            "effect_excluded": reading["effect_excluded"],
            "sides": reading["sides"],
            "fixed_design_reading": {"ci_low": pair["ci_low"], "ci_high": pair["ci_high"], "p_value": pair["p_value"]},
        }
        test, interval = f"{test}; verdict: {sequential.SEQUENCE_NAME}", sequential.SEQUENCE_NAME
    else:
        verdict, low, high, interval = (
            stats.paired_verdict(pair, margin=margin),
            pair["ci_low"],
            pair["ci_high"],
            stats.INTERVAL_NAME,
        )
    note = ""
    if margin and a_rate == 0.0 and b_rate == 0.0:
        # non-inferiority between two policies that never succeed says nothing
        verdict, note = "unresolved", "neither variant ever succeeded"
    needed, needed_text = _needed(pair, thesis_effect, margin, verdict)
    n_seeds = len(pair["seeds"])
    return {
        **_base(finding),
        "compared": [first, second],
        "verdict": verdict,
        "effect": pair["difference"],
        "thesis_effect": thesis_effect,
        "ci_low": low,
        "ci_high": high,
        "p_value": pair["p_value"],
        "n": n_seeds * pair["scenes"],
        "n_seeds": n_seeds,
        "n_scenes": pair["scenes"],
        "episodes_per_seed": pair["scenes"],
        "informative_scenes": pair["informative_scenes"],
        "min_informative_scenes": stats.MIN_INFORMATIVE_SCENES,
        "n_needed": needed,
        "n_needed_text": needed_text,
        "success": {first: a_rate, second: b_rate},
        "thesis_success": {first: thesis[0], second: thesis[1]},
        "discordant": {f"only_{first}": pair["only_a"], f"only_{second}": pair["only_b"]},
        "test": test,
        "interval": interval,
        "scene_identity": scene_identity(next(iter(one.values())), scenes),
        "scene_differences": [float(x) for x in pair["scene_differences"]],
        "seed_differences": {
            str(s): float(np.mean(_prefix(one, scenes)[s]) - np.mean(_prefix(two, scenes)[s])) for s in pair["seeds"]
        },
        **design,
        **_data_sources(one, two),
        **({"margin": margin} if margin else {}),
        **({"note": note} if note else {}),
    }


def _comparison(finding: Comparison, outcomes: Mapping) -> dict:
    return _paired(finding, finding.better, finding.worse, (finding.thesis_better, finding.thesis_worse), outcomes)


def _within(finding: Within, outcomes: Mapping) -> dict:
    thesis = (finding.thesis_variant, finding.thesis_reference)
    return _paired(finding, finding.variant, finding.reference, thesis, outcomes, margin=finding.margin)


def _most_failures(finding: MostFailures, outcomes: Mapping) -> dict:
    groups = [g for v in finding.variants if (g := outcomes.get((finding.chapter, v)))]
    if not groups:
        return _not_run(finding, f"not evaluated: {', '.join(finding.variants)}", SHARE_TEST)
    # the scenes every variant ran (rounds beyond the fixed ones are for the paired findings)
    scenes = min(len(r["successes"]) for g in groups for r in g.values())
    check_same_scenes(*groups, scenes=scenes)
    records = [r for g in groups for r in g.values()]
    tolerances = _one_cause_tolerance(records)
    of_cause, failed = np.zeros(scenes, int), np.zeros(scenes, int)
    for record in records:
        for scene, trial in enumerate(record.get("trial_results", [])[:scenes]):
            if not trial.get("success"):
                failed[scene] += 1
                of_cause[scene] += trial.get("cause") == finding.cause
    if not failed.sum():
        return _not_run(finding, "no failures to classify", SHARE_TEST)
    share = stats.clustered_share(of_cause, failed, seed=BOOTSTRAP_SEED)
    enough = share["informative_scenes"] >= stats.MIN_INFORMATIVE_SCENES and share["p_value"] < stats.ALPHA
    verdict = "unresolved"
    if enough and share["ci_low"] > 0.5:
        verdict = "holds"
    elif enough and share["ci_high"] < 0.5:
        verdict = "reversed"
    return {
        **_base(finding),
        "compared": [", ".join(finding.variants)],
        "verdict": verdict,
        "effect": share["share"] - 0.5,
        "thesis_effect": None,
        "ci_low": share["ci_low"] - 0.5,
        "ci_high": share["ci_high"] - 0.5,
        "p_value": share["p_value"],
        "n": int(failed.sum()),
        "n_seeds": len({int(r["seed"]) for r in records}),
        "n_scenes": share["scenes"],
        "informative_scenes": share["informative_scenes"],
        "min_informative_scenes": stats.MIN_INFORMATIVE_SCENES,
        "n_needed": None,
        "n_needed_text": "",
        "share": share["share"],
        "failures": int(failed.sum()),
        f"failures_{finding.cause}": int(of_cause.sum()),
        "test": SHARE_TEST + "; effect = share - 1/2",
        "interval": "percentile bootstrap over scenes",
        # the thresholds a relabelled chapter read its causes against (chapter 6: the run's envelope)
        **({"cause_tolerances": tolerances} if tolerances else {}),
    }


def _one_cause_tolerance(records: Sequence[dict]) -> dict | None:
    """The thresholds every record's causes were read against; records relabelled against
    different thresholds cannot be pooled into one share."""
    seen = {json.dumps(r.get("cause_tolerances"), sort_keys=True) for r in records}
    if len(seen) > 1:
        raise ValueError(f"failure causes read against different thresholds: {sorted(seen)}")
    return records[0].get("cause_tolerances")


Relabel = Callable[[dict], dict]


def evaluate_findings(
    findings: Sequence[Finding],
    eval_paths: Iterable[str | os.PathLike],
    *,
    relabel: Mapping[str, Relabel] | None = None,
) -> list[dict]:
    """Every finding's row.  ``relabel[chapter]``, where given, rewrites each of that chapter's
    eval records before testing (chapter 6 re-reads its failure causes against the grasp
    envelope measured in the same run)."""
    outcomes = load_outcomes(eval_paths)
    for (chapter, _), seeds in outcomes.items():
        if relabel and chapter in relabel:
            for seed, record in seeds.items():
                seeds[seed] = relabel[chapter](record)
    rows = []
    for finding in findings:
        if isinstance(finding, Comparison):
            rows.append(_comparison(finding, outcomes))
        elif isinstance(finding, Within):
            rows.append(_within(finding, outcomes))
        else:
            rows.append(_most_failures(finding, outcomes))
    return rows


def _pp(value) -> str:
    return "" if value is None else f"{100 * value:+.0f} pp"


def _design_cell(r: Mapping) -> str:
    """Which design read the verdict, after how many scenes a seed."""
    if r.get("design") == "sequential":
        at = r.get("decided_after_scenes")
        return f"sequential, {r.get('rounds')} × {r.get('round_scenes')}" + (f", decided at {at}" if at else "")
    return "fixed" if r.get("design") == "fixed" else ""


def _verdict_cell(r: Mapping) -> str:
    return f"**{r['verdict']}**" + (" (the thesis's effect excluded)" if r.get("effect_excluded") else "")


def findings_markdown(rows: Sequence[Mapping]) -> str:
    lines = [
        "## Findings",
        "",
        (
            "Each finding of the thesis tested on this run's evaluations. Effect: reproduced "
            "success(first) − success(second), pooled over seeds, with its 95% interval; thesis: the same "
            "difference in the thesis's table. Seeds × scenes: every seed meets the same evaluation scenes, so "
            "the scene is the unit of the test. Design: **fixed** (one evaluation of every model): a verdict "
            "needs the interval on one side, the test at p < 0.05 and at least "
            f"{stats.MIN_INFORMATIVE_SCENES} scenes where the variants differ; **sequential** (evaluation in "
            "rounds until decided, reap.core.rounds): the interval is a confidence sequence, valid at every "
            "round whatever round the rounds stopped at, and the verdict is its side (it is the test: the "
            "sequence excludes a value exactly where the betting test rejects it); where it lies inside ± the "
            "thesis's difference, the thesis's effect is excluded. n needed: scenes per seed for the fixed test "
            "to detect the thesis's difference at 80% power, from the per-scene spread measured here."
        ),
        "",
        (
            "| id | claim | compared | thesis | reproduced [95% CI] | p | seeds × scenes | differing scenes "
            "| design | n needed / seed | verdict |"
        ),
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        compared = " vs ".join(r.get("compared", [])) or "—"
        if r.get("share") is not None:
            reproduced = f"share {r['share']:.2f} [{r['ci_low'] + 0.5:.2f}, {r['ci_high'] + 0.5:.2f}]"
        elif r["effect"] is not None:
            reproduced = f"{_pp(r['effect'])} [{_pp(r['ci_low'])}, {_pp(r['ci_high'])}]"
        else:
            reproduced = r.get("note", "")
        p = format_number(r["p_value"], 3) if r["p_value"] is not None else ""
        design = f"{r['n_seeds']} × {r['n_scenes']}" if r.get("n_scenes") else ""
        lines.append(
            f"| {r['id']} | {r['claim']} (Table {r['table']}) | {compared} | {_pp(r['thesis_effect'])} | "
            f"{reproduced} | {p} | {design} | {r.get('informative_scenes', '')} | {_design_cell(r)} | "
            f"{r.get('n_needed_text', '')} | {_verdict_cell(r)} |"
        )
    for r in rows:
        if t := r.get("cause_tolerances"):
            lines += [
                "",
                (
                    f"Finding {r['id']} read each failure's cause against x–y {t['xy_mm']:g} mm, z {t['z_above_mm']:g} mm "
                    f"too high or {t['z_below_mm']:g} mm too low ({t['source']})."
                ),
            ]
    counts = {v: sum(r["verdict"] == v for r in rows) for v in VERDICTS}
    lines += [
        "",
        "Verdicts: " + ", ".join(f"{n} {v}" for v, n in counts.items()) + ".",
        "",
        f"Tests. Comparisons: {PAIRED_TEST}; 95% interval: {stats.INTERVAL_NAME}. Non-inferiority (a variant "
        f"costs at most a margin of success): {NON_INFERIORITY_TEST}; it holds when the interval lies above "
        "minus the margin and the test agrees. Failure causes: "
        + SHARE_TEST
        + ". Sequential design: "
        + sequential.SEQUENCE_NAME
        + " (one-sided bounds for non-inferiority).",
        "",
    ]
    return "\n".join(lines)


def write_findings(
    findings: Sequence[Finding],
    eval_paths: Sequence[str | os.PathLike],
    out_json,
    out_md,
    *,
    relabel: Mapping[str, Relabel] | None = None,
) -> list[dict]:
    rows = evaluate_findings(findings, eval_paths, relabel=relabel)
    payload = {
        "findings": rows,
        "verdicts": list(VERDICTS),
        "bootstrap_seed": BOOTSTRAP_SEED,
        "alpha": stats.ALPHA,
        "min_informative_scenes": stats.MIN_INFORMATIVE_SCENES,
    }
    atomic_write_text(out_json, json.dumps(payload, indent=2, sort_keys=True))
    atomic_write_text(out_md, findings_markdown(rows))
    return rows
