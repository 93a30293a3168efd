"""The thesis's findings, each tested on the reproduced evaluations: results/findings.{json,md}.

A finding is a claim of the thesis that one variant does better than another, that one
costs at most a margin of success against another (non-inferiority), or that failures are
mostly of one kind.  Each is tested on the per-episode outcomes that
evaluation recorded, paired where the episodes are shared (see ``reap.core.stats``), and
given a verdict:

* ``holds``: the 95 % interval of the reproduced effect lies on the thesis's side of zero
  (of minus the margin, for a non-inferiority claim);
* ``reversed``: it lies on the other side;
* ``unresolved``: it spans that bound (``n_needed`` says how many evaluation episodes per seed
  would resolve the thesis's effect at 80 % power);
* ``not_run``: the variants (or the chapter) are not part of the run.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from reap.core import stats
from reap.core.io import atomic_write_text
from reap.core.tables import format_number, load_eval

PAIRED_TEST = (
    "exact McNemar (scipy.stats.binomtest on the discordant pairs, pooled over seeds); "
    "95% interval: hierarchical bootstrap, seeds then episodes, pairs kept"
)
SHARE_TEST = "exact binomial test of the share against 1/2 (scipy.stats.binomtest), Clopper-Pearson interval"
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


@dataclass(frozen=True)
class Pending:
    """A finding of a chapter the workflow does not build yet."""

    id: str
    chapter: str
    table: str
    claim: str


Finding = Comparison | Within | MostFailures | Pending


def _chapter_of(path: str | os.PathLike, record: Mapping) -> str:
    for part in Path(path).parts:
        if re.fullmatch(r"ch\d+[a-z]?", part):  # ch4 ... ch7a
            return part
    return str(record.get("chapter", ""))


def load_outcomes(eval_paths: Iterable[str | os.PathLike]) -> dict[tuple[str, str], dict[int, dict]]:
    """{(chapter, variant): {seed: eval record}} from eval.json files."""
    out: dict[tuple[str, str], dict[int, dict]] = {}
    for path in eval_paths:
        record = load_eval(path, ("variant", "seed", "successes"))
        key = (_chapter_of(path, record), str(record["variant"]))
        seed = int(record["seed"])
        if seed in out.setdefault(key, {}):
            raise ValueError(f"{path}: a second eval.json for {key[1]} seed {seed}")
        out[key][seed] = record
    return out


def _verdict(ci_low: float, ci_high: float) -> str:
    if ci_low > 0:
        return "holds"
    if ci_high < 0:
        return "reversed"
    return "unresolved"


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
        "n_needed": None,
        "test": test,
        "note": why,
    }


def _paired(finding, first: str, second: str, thesis: tuple[float, float], outcomes: Mapping, margin: float = 0.0):
    """The paired comparison success(first) - success(second); its verdict against -margin."""
    one, two = outcomes.get((finding.chapter, first)), outcomes.get((finding.chapter, second))
    missing = [v for v, o in ((first, one), (second, two)) if not o]
    if missing:
        return _not_run(finding, f"not evaluated: {', '.join(missing)}", PAIRED_TEST)
    a, b, seeds = stats.paired_outcomes(
        {s: r["successes"] for s, r in one.items()}, {s: r["successes"] for s, r in two.items()}
    )
    effect = float(a.mean() - b.mean())
    ci_low, ci_high = stats.hierarchical_bootstrap(a, b, seed=BOOTSTRAP_SEED)
    mcnemar = stats.mcnemar_exact(a, b)
    pairs = a.size
    thesis_effect = thesis[0] - thesis[1]
    needed = (
        None if margin else stats.mcnemar_pairs_needed(thesis_effect, (mcnemar["only_a"] + mcnemar["only_b"]) / pairs)
    )
    return {
        **_base(finding),
        "compared": [first, second],
        # non-inferiority between two policies that never succeed says nothing: unresolved
        "verdict": "unresolved" if margin and not (a.any() or b.any()) else _verdict(ci_low + margin, ci_high + margin),
        "effect": effect,
        "thesis_effect": thesis_effect,
        "ci_low": ci_low,
        "ci_high": ci_high,
        "p_value": mcnemar["p_value"],
        "n": pairs,
        "n_seeds": len(seeds),
        "episodes_per_seed": a.shape[1],
        "n_needed": None if needed is None else int(math.ceil(needed / len(seeds))),
        "success": {first: float(a.mean()), second: float(b.mean())},
        "thesis_success": {first: thesis[0], second: thesis[1]},
        "discordant": {f"only_{first}": mcnemar["only_a"], f"only_{second}": mcnemar["only_b"]},
        "test": PAIRED_TEST
        + (f"; non-inferiority: holds when the interval lies above -{100 * margin:.0f} pp" if margin else ""),
        **({"margin": margin} if margin else {}),
    }


def _comparison(finding: Comparison, outcomes: Mapping) -> dict:
    return _paired(finding, finding.better, finding.worse, (finding.thesis_better, finding.thesis_worse), outcomes)


def _within(finding: Within, outcomes: Mapping) -> dict:
    thesis = (finding.thesis_variant, finding.thesis_reference)
    return _paired(finding, finding.variant, finding.reference, thesis, outcomes, margin=finding.margin)


def _most_failures(finding: MostFailures, outcomes: Mapping) -> dict:
    records = [r for v in finding.variants for r in (outcomes.get((finding.chapter, v)) or {}).values()]
    if not records:
        return _not_run(finding, f"not evaluated: {', '.join(finding.variants)}", SHARE_TEST)
    failed = [t for r in records for t in r.get("trial_results", []) if not t.get("success")]
    if not failed:
        return _not_run(finding, "no failures to classify", SHARE_TEST)
    of_cause = sum(1 for t in failed if t.get("cause") == finding.cause)
    share = stats.proportion_test(of_cause, len(failed), 0.5)
    return {
        **_base(finding),
        "compared": [", ".join(finding.variants)],
        "verdict": _verdict(share["ci_low"] - 0.5, share["ci_high"] - 0.5),
        "effect": share["share"] - 0.5,
        "thesis_effect": None,
        "ci_low": share["ci_low"] - 0.5,
        "ci_high": share["ci_high"] - 0.5,
        "p_value": share["p_value"],
        "n": len(failed),
        "n_needed": None,
        "share": share["share"],
        "failures": len(failed),
        f"failures_{finding.cause}": of_cause,
        "test": SHARE_TEST + "; effect = share - 1/2",
    }


def evaluate_findings(findings: Sequence[Finding], eval_paths: Iterable[str | os.PathLike]) -> list[dict]:
    outcomes = load_outcomes(eval_paths)
    rows = []
    for finding in findings:
        if isinstance(finding, Comparison):
            rows.append(_comparison(finding, outcomes))
        elif isinstance(finding, Within):
            rows.append(_within(finding, outcomes))
        elif isinstance(finding, MostFailures):
            rows.append(_most_failures(finding, outcomes))
        else:
            rows.append(_not_run(finding, f"{finding.chapter} is not part of the workflow yet"))
    return rows


def _pp(value) -> str:
    return "" if value is None else f"{100 * value:+.0f} pp"


def findings_markdown(rows: Sequence[Mapping]) -> str:
    lines = [
        "## Findings",
        "",
        (
            "Each finding of the thesis tested on this run's evaluations. Effect: reproduced "
            "success(first) − success(second), pooled over seeds, with its 95% interval; thesis: the same "
            "difference in the thesis's table. n: paired evaluation episodes (episodes × seeds); n needed: "
            "evaluation episodes per seed for McNemar's test to detect the thesis's difference at 80% power, "
            "given the discordance measured here."
        ),
        "",
        "| id | claim | compared | thesis | reproduced [95% CI] | p | n | n needed / seed | verdict |",
        "|---|---|---|---|---|---|---|---|---|",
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
        lines.append(
            f"| {r['id']} | {r['claim']} (Table {r['table']}) | {compared} | {_pp(r['thesis_effect'])} | "
            f"{reproduced} | {p} | {r['n'] or ''} | {r['n_needed'] or ''} | **{r['verdict']}** |"
        )
    counts = {v: sum(r["verdict"] == v for r in rows) for v in VERDICTS}
    lines += [
        "",
        "Verdicts: " + ", ".join(f"{n} {v}" for v, n in counts.items()) + ".",
        "",
        f"Tests. Comparisons: {PAIRED_TEST}; the evaluation episodes are the same for every variant, "
        "so outcomes pair episode by episode. A claim that one variant costs at most a margin of success "
        "(non-inferiority) holds when the interval lies above minus that margin. Failure causes: " + SHARE_TEST + ".",
        "",
    ]
    return "\n".join(lines)


def write_findings(
    findings: Sequence[Finding], eval_paths: Sequence[str | os.PathLike], out_json, out_md
) -> list[dict]:
    rows = evaluate_findings(findings, eval_paths)
    payload = {"findings": rows, "verdicts": list(VERDICTS), "bootstrap_seed": BOOTSTRAP_SEED}
    atomic_write_text(out_json, json.dumps(payload, indent=2, sort_keys=True))
    atomic_write_text(out_md, findings_markdown(rows))
    return rows
