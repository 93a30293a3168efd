"""``reap plan``: what the run cost, and what deciding each open finding would cost.

It reads the benchmark files Snakemake wrote for every job (``results/benchmarks/<rule>/
<job>.tsv``: its seconds and peak memory) and the findings (``results/findings.json``), and
prints, per chapter:

* the measured job-minutes of its data, tuning, training and evaluation jobs, and of one
  evaluation round (a round of every model; the evaluation rounds of reap.core.rounds);
* for each finding still open, the rounds a decision is expected to take: the rounds' rule
  (the confidence sequence of reap.core.sequential, read after each round) simulated
  forward from the scenes run so far, the next scenes resampled from the per-scene
  differences measured (the current estimate and its spread), and their cost on ``cores``;
* where the seed-to-seed spread of the difference outweighs the scene-to-scene one (more
  scenes then sharpen the verdict on these seeds, not on the recipe), the cost of one more
  seed: its trainings and its evaluation rounds;
* for the thesis's own design (its trials per model, three seeds), the smallest difference
  that design detects at 80 % power with the spread measured here, and the findings whose
  thesis effect is below it: those the thesis's own evaluation could not have decided.
"""

from __future__ import annotations

import csv
import json
import math
import os
import re
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import stats as scipy_stats

from reap.core import sequential

STAGES = ("data", "tuning", "training", "evaluation", "other")
_STAGE_OF = (
    ("tuning", re.compile(r"tune")),
    ("training", re.compile(r"train")),
    ("evaluation", re.compile(r"evaluate|expert_trace|decide|_eval$")),
    ("data", re.compile(r"generate|shard|spiral|demo|detection|source|obs|raw|data")),
)
_ROUND = re.compile(r"-round(\d+)$")


@dataclass(frozen=True)
class Job:
    chapter: str
    rule: str
    name: str
    seconds: float
    max_rss_mb: float | None

    @property
    def stage(self) -> str:
        suffix = self.rule[len(self.chapter) + 1 :] if self.rule.startswith(self.chapter + "_") else self.rule
        return next((stage for stage, pattern in _STAGE_OF if pattern.search(suffix)), "other")

    @property
    def round(self) -> int | None:
        m = _ROUND.search(self.name)
        return int(m.group(1)) if m and self.stage == "evaluation" else None


def read_benchmarks(directory: str | os.PathLike) -> list[Job]:
    """Every job's benchmark file under ``directory`` (one folder per rule)."""
    jobs = []
    for path in sorted(Path(directory).glob("*/*.tsv")):
        rule = path.parent.name
        chapter = rule.split("_", 1)[0]
        with open(path, encoding="utf-8") as handle:
            rows = list(csv.DictReader(handle, delimiter="\t"))
        if not rows:
            raise ValueError(f"{path}: an empty benchmark file")
        row = rows[-1]
        try:
            seconds = float(row["s"])
        except (KeyError, ValueError) as error:
            raise ValueError(f"{path}: no seconds column 's' ({error})") from error
        rss = row.get("max_rss")
        jobs.append(Job(chapter, rule, path.stem, seconds, float(rss) if rss not in (None, "", "-") else None))
    return jobs


def chapter_costs(jobs: Sequence[Job]) -> dict[str, dict]:
    """Per chapter: job-minutes per stage, the jobs, and the job-minutes of one evaluation round
    (round 0's evaluation jobs: every model once) and of one model's round."""
    out: dict[str, dict] = {}
    for chapter in sorted({j.chapter for j in jobs}):
        mine = [j for j in jobs if j.chapter == chapter]
        minutes = {stage: sum(j.seconds for j in mine if j.stage == stage) / 60 for stage in STAGES}
        first_round = [j for j in mine if j.round == 0]
        out[chapter] = {
            "minutes": minutes,
            "total_minutes": sum(minutes.values()),
            "jobs": len(mine),
            "round_minutes": sum(j.seconds for j in first_round) / 60,
            "model_round_minutes": (np.mean([j.seconds for j in first_round]) / 60) if first_round else None,
            "rounds_run": len({j.round for j in mine if j.round is not None}),
            "peak_rss_mb": max((j.max_rss_mb or 0.0) for j in mine),
            "train_minutes_per_model": _mean_minutes(j for j in mine if j.stage == "training"),
        }
    return out


def _mean_minutes(jobs) -> float | None:
    values = [j.seconds / 60 for j in jobs]
    return float(np.mean(values)) if values else None


def expected_rounds(
    differences: Sequence[float],
    *,
    round_scenes: int,
    margin: float = 0.0,
    alpha: float = sequential.ALPHA,
    horizon_rounds: int = 50,
    n_sims: int = 400,
    seed: int = 0,
) -> dict:
    """The rounds beyond those run until the rounds' rule decides, simulated: the scenes run so
    far, then scenes resampled from them (the current estimate and spread), read after each
    round.  Returns the median and mean extra rounds among the simulations that decided within
    ``horizon_rounds``, and how many did."""
    d = np.asarray(differences, float)
    if d.size == 0:
        return {"decided_share": 0.0, "median_rounds": None, "mean_rounds": None, "horizon_rounds": horizon_rounds}
    rng = np.random.default_rng(seed)
    future = rng.choice(d, size=(n_sims, horizon_rounds * round_scenes), replace=True)
    x = np.concatenate([np.broadcast_to(d, (n_sims, d.size)), future], axis=1)
    y = sequential.to_unit(x, -1.0, 1.0)
    null = float(sequential.to_unit(-float(margin), -1.0, 1.0))
    if margin:
        decided = sequential.rejected_by(y, null, alpha=alpha, side=sequential.GREATER) | sequential.rejected_by(
            y, null, alpha=alpha, side=sequential.LESS
        )
    else:
        decided = sequential.rejected_by(y, null, alpha=alpha, side=sequential.TWO_SIDED)
    checks = d.size + np.arange(1, horizon_rounds + 1) * round_scenes - 1
    at = decided[:, checks]
    ever = at.any(axis=1)
    rounds = at.argmax(axis=1) + 1
    return {
        "decided_share": float(ever.mean()),
        "median_rounds": float(np.median(rounds[ever])) if ever.any() else None,
        "mean_rounds": float(rounds[ever].mean()) if ever.any() else None,
        "horizon_rounds": horizon_rounds,
    }


def seed_versus_scene_spread(row: Mapping) -> dict | None:
    """The variance of the difference that comes from seeds (across seeds' mean differences) and
    from scenes (of the scene mean, over the scenes run); None without per-seed records."""
    per_seed = row.get("seed_differences")
    d = np.asarray(row.get("scene_differences") or [], float)
    if not per_seed or len(per_seed) < 2 or d.size < 2:
        return None
    seed_var = float(np.var(list(per_seed.values()), ddof=1)) / len(per_seed)
    scene_var = float(np.var(d, ddof=1)) / d.size
    return {"seed_variance": seed_var, "scene_variance": scene_var, "seeds_dominate": seed_var > scene_var}


def thesis_detectable_effect(
    row: Mapping, thesis_trials: int, seeds: int = 3, alpha: float = sequential.ALPHA, power: float = 0.8
) -> float | None:
    """The smallest difference the thesis's design (``thesis_trials`` scenes, ``seeds`` seeds)
    detects at ``power``: (z_{1-alpha/2} + z_power) sd / sqrt(n), the spread sd of a scene's
    seed-mean difference as measured here, or, where nothing was measured, as independent
    seeds' outcomes at the thesis's success rates give it."""
    d = np.asarray(row.get("scene_differences") or [], float)
    if d.size > 1 and float(np.std(d, ddof=1)) > 0:
        sd = float(np.std(d, ddof=1)) * math.sqrt(row.get("n_seeds", seeds) / seeds)
    else:
        rates = list((row.get("thesis_success") or {}).values())
        if len(rates) != 2:
            return None
        sd = math.sqrt(sum(p * (1 - p) for p in rates) / seeds)
    sided = 1 if row.get("margin") else 2
    z = scipy_stats.norm.ppf(1 - alpha / sided) + scipy_stats.norm.ppf(power)
    return float(z * sd / math.sqrt(thesis_trials))


def plan(
    jobs: Sequence[Job],
    findings: Sequence[Mapping],
    *,
    cores: int,
    thesis_trials: Mapping[str, int],
    seeds: int = 3,
) -> dict:
    """Everything ``reap plan`` prints, as data."""
    costs = chapter_costs(jobs)
    open_rows, thesis_rows = [], []
    for row in findings:
        if row.get("verdict") not in ("holds", "reversed", "unresolved") or row.get("effect") is None:
            continue
        chapter = row["chapter"]
        cost = costs.get(chapter, {})
        if "thesis_effect" in row and row["thesis_effect"] is not None and chapter in thesis_trials:
            mde = thesis_detectable_effect(row, thesis_trials[chapter], seeds)
            if mde is not None:
                thesis_rows.append({
                    "id": row["id"], "chapter": chapter, "thesis_effect": row["thesis_effect"],
                    "detectable": mde, "thesis_trials": thesis_trials[chapter],
                    "could_decide": abs(row["thesis_effect"]) + (row.get("margin") or 0.0) >= mde,
                })  # fmt: skip
        decided = row["verdict"] != "unresolved" or row.get("effect_excluded")
        if decided or not row.get("scene_differences"):
            continue
        k = int(row.get("round_scenes") or row.get("n_scenes") or 1)
        forward = expected_rounds(row["scene_differences"], round_scenes=k, margin=float(row.get("margin") or 0.0))
        model_round = cost.get("model_round_minutes")
        per_round = model_round * 2 * int(row.get("n_seeds") or seeds) if model_round else None
        spread = seed_versus_scene_spread(row)
        seed_cost = None
        if spread and spread["seeds_dominate"] and cost.get("train_minutes_per_model"):
            rounds_so_far = max(1, int(row.get("rounds") or 1))
            seed_cost = 2 * cost["train_minutes_per_model"] + 2 * rounds_so_far * (model_round or 0.0)
        rounds = forward["median_rounds"]
        open_rows.append({
            "id": row["id"], "chapter": chapter, "effect": row["effect"], "scenes": row.get("n_scenes"),
            "round_scenes": k, "forward": forward, "round_minutes": per_round,
            "minutes_to_decide": None if rounds is None or per_round is None else rounds * per_round,
            "wall_minutes_to_decide": None if rounds is None or per_round is None else rounds * per_round / cores,
            "spread": spread, "one_more_seed_minutes": seed_cost,
        })  # fmt: skip
    return {"cores": cores, "chapters": costs, "open": open_rows, "thesis_design": thesis_rows}


def _minutes(value) -> str:
    return "—" if value is None else f"{value:.1f}"


def render(result: Mapping) -> str:
    """The plan as Markdown."""
    lines = ["## Measured cost per chapter (job-minutes, results/benchmarks)", ""]
    lines += ["| chapter | data | tuning | training | evaluation | other | total | one round | rounds run | jobs |"]
    lines += ["|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for chapter, c in result["chapters"].items():
        m = c["minutes"]
        lines.append(
            f"| {chapter} | {m['data']:.1f} | {m['tuning']:.1f} | {m['training']:.1f} | {m['evaluation']:.1f} "
            f"| {m['other']:.1f} | {c['total_minutes']:.1f} | {c['round_minutes']:.1f} | {c['rounds_run']} | {c['jobs']} |"
        )
    lines += ["", f"## Open findings: expected rounds to a decision, and their cost on {result['cores']} cores", ""]
    if not result["open"]:
        lines.append("No open finding.")
    else:
        lines += [("| finding | effect | scenes run | rounds of | decided within 50 rounds | median rounds more "
                  "| job-minutes | wall minutes | seeds dominate | one more seed (job-minutes) |")]  # fmt: skip
        lines += ["|---|---:|---:|---:|---:|---:|---:|---:|---|---:|"]
        for r in result["open"]:
            f, s = r["forward"], r["spread"]
            lines.append(
                f"| {r['id']} | {100 * r['effect']:+.0f} pp | {r['scenes']} | {r['round_scenes']} "
                f"| {100 * f['decided_share']:.0f} % | {_minutes(f['median_rounds'])} | {_minutes(r['minutes_to_decide'])} "
                f"| {_minutes(r['wall_minutes_to_decide'])} | {'yes' if s and s['seeds_dominate'] else 'no' if s else '—'} "
                f"| {_minutes(r['one_more_seed_minutes'])} |"
            )
    lines += ["", "## The thesis's own design", ""]
    lines += ["| finding | thesis effect | thesis trials × 3 seeds detect (80 % power) | could it decide? |"]
    lines += ["|---|---:|---:|---|"]
    for r in result["thesis_design"]:
        lines.append(
            f"| {r['id']} | {100 * r['thesis_effect']:+.0f} pp | ≥ {100 * r['detectable']:.0f} pp ({r['thesis_trials']}) "
            f"| {'yes' if r['could_decide'] else '**no**'} |"
        )
    undecidable = [r["id"] for r in result["thesis_design"] if not r["could_decide"]]
    lines += ["", f"Findings the thesis's design could not decide: {', '.join(undecidable) or 'none'}.", ""]
    return "\n".join(lines)


def load_findings(path: str | os.PathLike) -> list[dict]:
    try:
        return list(json.loads(Path(path).read_text(encoding="utf-8"))["findings"])
    except (OSError, json.JSONDecodeError, KeyError) as error:
        raise ValueError(f"{path}: not a findings.json ({error})") from error


def rounds_by_chapter(jobs: Sequence[Job]) -> dict[str, int]:
    counts: dict[str, set] = defaultdict(set)
    for j in jobs:
        if j.round is not None:
            counts[j.chapter].add(j.round)
    return {c: len(r) for c, r in counts.items()}
