"""results/report.md: every reproduced table and figure in one readable Markdown page.

One section per chapter that has outputs (tables embedded, figures as images), then the run
times of the jobs (from Snakemake's benchmark files) and the provenance that is cheap to
collect: commit, interpreter, platform, package versions, config files and their hashes.
The chapters' titles, summaries and captions come from the chapter packages (reap.chapters);
a chapter without outputs is listed as pending.
"""

from __future__ import annotations

import csv
import datetime as _dt
import importlib.metadata
import json
import math
import os
import platform
import re
from collections.abc import Mapping, Sequence
from pathlib import Path

from reap.core.io import atomic_write_text, file_digest
from reap.core.provenance import git_commit, git_dirty

PACKAGES = ("reap", "torch", "numpy", "pybullet", "gymnasium", "mujoco", "robosuite", "snakemake", "mlflow")

_CHAPTER_RE = re.compile(r"^ch\d+[a-z]?$")  # ch4 ... ch7a


def _chapter_of(path: Path) -> str | None:
    for part in path.parts:
        if _CHAPTER_RE.match(part):
            return part
    return None


def _rel(path: Path, base: Path) -> str:
    return Path(os.path.relpath(path.resolve(), base.resolve())).as_posix()


def _caption(path: Path, captions: Mapping[str, str]) -> str:
    stem = path.stem
    if stem in captions:
        return captions[stem]
    m = re.match(r"^(table|fig)_(\d+)_(\d+)", stem)
    if m:
        return f"{'Table' if m.group(1) == 'table' else 'Fig'} {m.group(2)}.{m.group(3)}"
    return stem.replace("_", " ")


def _chapter_section(
    chapter: str, files: list[Path], base: Path, chapters: Mapping[str, tuple[str, str]], captions: Mapping[str, str]
) -> list[str]:
    title, blurb = chapters.get(chapter, (f"Chapter {chapter[2:]}", ""))
    lines = [f"## {title}", ""]
    if blurb:
        lines += [blurb, ""]
    by_stem: dict[str, dict[str, Path]] = {}
    for f in files:
        by_stem.setdefault(f.stem, {})[f.suffix.lower()] = f
    tables = sorted(s for s in by_stem if s.startswith("table"))
    figures = sorted(s for s in by_stem if s.startswith("fig"))
    others = sorted(s for s in by_stem if s not in tables and s not in figures)
    for stem in tables:
        variants = by_stem[stem]
        lines += [f"### {_caption(Path(stem), captions)}", ""]
        if ".md" in variants:
            lines += [variants[".md"].read_text(encoding="utf-8").strip(), ""]
        links = [f"[{ext[1:].upper()}]({_rel(p, base)})" for ext, p in sorted(variants.items())]
        lines += ["Files: " + " · ".join(links), ""]
    for stem in figures:
        variants = by_stem[stem]
        caption = _caption(Path(stem), captions)
        lines += [f"### {caption.split(':')[0]}", ""]
        image = variants.get(".png") or variants.get(".svg") or variants.get(".jpg")
        if image is not None:
            lines += [f"![{caption}]({_rel(image, base)})", ""]
        lines += [f"*{caption}*", ""]
        links = [f"[{ext[1:].upper()}]({_rel(p, base)})" for ext, p in sorted(variants.items())]
        lines += ["Files: " + " · ".join(links), ""]
    for stem in others:
        for _ext, p in sorted(by_stem[stem].items()):
            lines.append(f"- [{_rel(p, base)}]({_rel(p, base)})")
        lines.append("")
    return lines


def _format_value(value) -> str:
    return f"{value:.3g}" if isinstance(value, float) else str(value)


def _tuning_section(summaries: list[Path], base: Path) -> list[str]:
    """One row per Optuna study: best objective, best parameters, importances, trial counts."""
    import json

    lines = [
        "## Hyperparameter search (Optuna)",
        "",
        (
            "One study per chapter and variant (seeded TPE sampler; the pruner, where there is one, "
            "reads the per-epoch validation figure). Training uses each study's best parameters."
        ),
        "",
        "| chapter | variant | objective | pruner | best | best parameters | importance | trials (complete / pruned) | history |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for path in summaries:
        data = json.loads(path.read_text())
        chapter = _chapter_of(path) or ""
        # results/<chapter>/[<task>/]<variant>/tune/summary.json: the task, where there is one, names it too
        parts = path.parts
        variant = "/".join(parts[parts.index(chapter) + 1 : -2]) if chapter in parts else path.parent.parent.name
        params = ", ".join(f"{k.split('.')[-1]}={_format_value(v)}" for k, v in sorted(data["best_params"].items()))
        importances = data.get("importances") or {}
        importance = (
            ", ".join(
                f"{k.split('.')[-1]} {v:.2f}"
                for k, v in sorted(importances.items(), key=lambda kv: -kv[1])
                if isinstance(v, (int, float))
            )
            or "—"
        )
        states = [t["state"] for t in data.get("trials", [])]
        history = path.with_name("history.png")
        link = f"[plot]({_rel(history, base)})" if history.exists() else "—"
        lines.append(
            f"| {chapter} | {variant} | {data.get('objective', '')} ({data['direction']}) | {data.get('pruner', '—')} | "
            f"{data['best_value']:.4g} | {params} | "
            f"{importance} | {states.count('COMPLETE')} / {states.count('PRUNED')} | {link} |"
        )
    return lines + [""]


def _float(value) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def read_benchmarks(paths: Sequence[Path]) -> dict[str, dict]:
    """Per rule: number of jobs, total / max wall seconds and max RSS from benchmark TSVs."""
    stats: dict[str, dict] = {}
    for path in paths:
        rule = path.parent.name
        with open(path, encoding="utf-8", newline="") as fh:
            rows = list(csv.DictReader(fh, delimiter="\t"))
        s = stats.setdefault(rule, {"jobs": 0, "total_s": 0.0, "max_s": 0.0, "max_rss_mb": math.nan})
        for row in rows:
            seconds = _float(row.get("s"))
            rss = _float(row.get("max_rss"))
            s["jobs"] += 1
            if not math.isnan(seconds):
                s["total_s"] += seconds
                s["max_s"] = max(s["max_s"], seconds)
            if not math.isnan(rss):
                s["max_rss_mb"] = rss if math.isnan(s["max_rss_mb"]) else max(s["max_rss_mb"], rss)
    return stats


def _runtime_section(paths: list[Path]) -> list[str]:
    if not paths:
        return []
    stats = read_benchmarks(paths)
    lines = [
        "## Run times",
        "",
        (
            "Wall-clock time of each job as Snakemake measured it (jobs run in parallel, so the "
            "elapsed time of the whole run is shorter than the sum)."
        ),
        "",
        "| Rule | Jobs | Total (min) | Mean (s) | Max (s) | Max RSS (MB) |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    grand = 0.0
    for rule in sorted(stats):
        s = stats[rule]
        grand += s["total_s"]
        mean = s["total_s"] / s["jobs"] if s["jobs"] else math.nan
        rss = "—" if math.isnan(s["max_rss_mb"]) else f"{s['max_rss_mb']:.0f}"
        lines.append(f"| {rule} | {s['jobs']} | {s['total_s'] / 60:.1f} | {mean:.1f} | {s['max_s']:.1f} | {rss} |")
    lines += [f"| **all** | {sum(s['jobs'] for s in stats.values())} | {grand / 60:.1f} | | | |", ""]
    return lines


def _commit() -> str:
    sha = git_commit()
    if sha == "unknown":
        return "unknown (not a git checkout, or no commit yet)"
    return f"{sha}{' (with uncommitted changes)' if git_dirty() else ''}"


def _version(name: str) -> str:
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def _provenance_section(configs: list[Path], base: Path) -> list[str]:
    now = _dt.datetime.now(_dt.UTC).replace(microsecond=0).isoformat()
    lines = [
        "## Provenance",
        "",
        f"- Built: {now}",
        f"- Commit: `{_commit()}`",
        f"- Python {platform.python_version()} on {platform.platform()}, {os.cpu_count()} CPU cores",
        "- Packages: " + ", ".join(f"{p} {_version(p)}" for p in PACKAGES),
    ]
    if configs:
        lines.append("- Config files (later ones override earlier ones):")
        for c in configs:
            lines.append(f"  - `{_rel(c, Path.cwd())}` sha256 `{file_digest(c)[:16]}`")
    uri = os.environ.get("MLFLOW_TRACKING_URI", "sqlite:///results/mlflow.db")
    lines += [
        f"- MLflow runs (one per training and evaluation job): `mlflow ui --backend-store-uri {uri}`",
        "",
    ]
    return lines


def _table_checks(paths: list[Path]) -> list[tuple[Path, dict, dict]]:
    from reap.core.provenance import check_table

    out = []
    for p in paths:
        prov = json.loads(p.read_text(encoding="utf-8"))
        out.append((p, prov, check_table(prov)))
    return out


def _short(values: Sequence[str], n: int = 12) -> str:
    return ", ".join(f"`{v[:n]}`" for v in values) or "none recorded"


def _traceability_section(checks: list[tuple[Path, dict, dict]], base: Path) -> list[str]:
    """Per table: the commits and code behind its runs, and what differs from the current tree."""
    lines = [
        "## Where the numbers came from",
        "",
        (
            "Each table's `<table>.provenance.json` lists, per row and seed, the evaluation and training "
            "runs behind it: commit, code hash, config hash, sha256 of every data file read and the MLflow "
            "run id. Snakemake does not rerun jobs when code inside `src/reap` changes; results made by "
            "code that differs from the current tree are flagged here, with the command that reruns them."
        ),
        "",
    ]
    for path, prov, check in checks:
        runs = sum(len(v) for v in prov["rows"].values())
        same = "one commit and one code hash" if prov["one_commit_and_code"] else "more than one commit or code hash"
        dirty = " (some with uncommitted changes)" if prov.get("any_dirty") else ""
        lines += [
            f"### {prov['table']} ([provenance]({_rel(path, base)}))",
            "",
            (
                f"- {runs} evaluations; their runs come from {same}{dirty}: commits {_short(prov['commits'])}, "
                f"code {_short(prov['code_hashes'])}."
            ),
        ]
        if check["stale"]:
            parts = ", ".join(f"`{p}`" for p in check["differing_parts"])
            lines += [
                (
                    f"- **Stale:** {len(check['stale'])} of them were made by code that differs from the current "
                    f"tree (in {parts}). Rerun exactly those: `{check['rerun']}`"
                ),
            ]
        else:
            lines.append("- Every result was made by the code of the current tree.")
        if check["missing_checkpoints"]:
            lines.append(
                f"- **Missing checkpoints:** {len(check['missing_checkpoints'])} models behind this table are gone "
                f"({', '.join(f'`{m}`' for m in check['missing_checkpoints'])}). Restore them: `{check['restore']}`"
            )
        lines.append("")
    return lines


def build_report(
    inputs: Sequence[str | os.PathLike],
    out: str | os.PathLike,
    *,
    chapters: Mapping[str, tuple[str, str]] | None = None,
    captions: Mapping[str, str] | None = None,
) -> str:
    """Write the Markdown report at ``out`` from the given outputs; returns its text.

    ``inputs`` may hold chapter outputs (``.../ch<N>/...``: tables as .md/.csv, figures as
    .png/.pdf), Snakemake benchmark TSVs (``.../benchmarks/<rule>/...``) and config YAMLs.
    ``chapters`` maps a chapter directory name to its (title, summary), in the order the
    status table lists them; ``captions`` maps a table's or figure's file stem to its caption.
    """
    chapters_known, captions = dict(chapters or {}), dict(captions or {})
    out = Path(out)
    base = out.parent
    chapters: dict[str, list[Path]] = {}
    benchmarks: list[Path] = []
    configs: list[Path] = []
    tune_summaries: list[Path] = []
    findings: list[Path] = []
    provenance: list[Path] = []
    for item in inputs:
        p = Path(item)
        if not p.exists():
            raise FileNotFoundError(f"build_report: input {p} does not exist")
        if p.name == "findings.md" and _chapter_of(p) is None:
            findings.append(p)
        elif p.name.endswith(".provenance.json"):
            provenance.append(p)
        elif "benchmarks" in p.parts and p.suffix == ".tsv":
            benchmarks.append(p)
        elif p.name == "summary.json" and p.parent.name == "tune":
            tune_summaries.append(p)
        elif p.suffix in (".yaml", ".yml") and _chapter_of(p) is None:
            configs.append(p)
        else:
            chapter = _chapter_of(p)
            chapters.setdefault(chapter or "other", []).append(p)

    def chapter_key(ch: str) -> tuple:  # ch4 < ch5 < ... < ch7a < ch7b < other
        return (0, int(ch[2:].rstrip("abcdefghijklmnopqrstuvwxyz")), ch) if _CHAPTER_RE.match(ch) else (1, 0, ch)

    present = sorted(chapters, key=chapter_key)
    lines = [
        "# reap: reproduced results",
        "",
        (
            "Reproduction of *Reaping the Rewards of Autonomous Robotic Harvesting* (imitation "
            "learning for mushroom picking). Every table and figure below is an output of the "
            "Snakemake workflow; the thesis's numbers stand beside the reproduced ones. The hardware "
            "experiments are reproduced as simulated analogues."
        ),
        "",
    ]
    checks = _table_checks(sorted(provenance))
    for p in findings:  # the report opens with what the run found
        lines += [p.read_text(encoding="utf-8").strip(), "", f"Files: [MD]({_rel(p, base)})", ""]
    n_stale = sum(len(c["stale"]) for _, _, c in checks)
    n_missing = sum(len(c["missing_checkpoints"]) for _, _, c in checks)
    if n_stale or n_missing:
        lines += [
            (
                f"> **Warning:** {n_stale} results were made by code that differs from the current tree and "
                f"{n_missing} checkpoints are missing; see *Where the numbers came from* for the commands "
                "that redo them."
            ),
            "",
        ]
    lines += ["## Chapters", "", "| Chapter | Status |", "|---|---|"]
    for ch, (title, _) in chapters_known.items():
        status = "reproduced below" if ch in chapters else "not yet part of the workflow"
        lines.append(f"| {title} | {status} |")
    lines.append("")
    for ch in present:
        if ch == "other":
            lines += ["## Other outputs", ""]
            lines += [f"- [{_rel(p, base)}]({_rel(p, base)})" for p in sorted(chapters[ch])] + [""]
        else:
            lines += _chapter_section(ch, sorted(chapters[ch]), base, chapters_known, captions)
    if checks:
        lines += _traceability_section(checks, base)
    if tune_summaries:
        lines += _tuning_section(sorted(tune_summaries), base)
    lines += _runtime_section(sorted(benchmarks))
    lines += _provenance_section(configs, base)
    text = "\n".join(lines).rstrip() + "\n"
    atomic_write_text(out, text)
    return text
