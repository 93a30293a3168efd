"""Where every number came from: the commit, code, config and data behind each run and table.

A run's record (``run_provenance``) goes into its train_metrics.json or eval.json (and a
trained model's checkpoint, so its evaluation carries the training record along).  A
table's record (``table_provenance``) gathers those records per row.  ``check_table``
compares a table's records with the code of the current tree.

Why results are flagged instead of rerun: Snakemake reruns a job when its inputs, params or
rule text change, not when code inside the ``reap`` package changes.  Making every job
depend on every source file would retrain the whole thesis after a comment edit.  So each
result records a hash of the code that made it, and the report names the results whose
code differs from the current tree, with the one command that reruns exactly those.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import subprocess
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from reap.core.io import file_digest

PACKAGE_ROOT = Path(__file__).resolve().parents[1]  # src/reap
# Code every chapter runs; a chapter's own package is added per chapter.
SHARED_CODE = ("core", "sims", "chapters.py", "cli.py", "__init__.py")


def canonical_json(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)


def config_hash(params: Mapping) -> str:
    """First 12 hex digits of sha256 over the canonical JSON of ``params``."""
    return hashlib.sha256(canonical_json(params).encode("utf-8")).hexdigest()[:12]


def _git(*args: str, cwd: str | os.PathLike | None = None) -> str | None:
    try:
        out = subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, timeout=10, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def git_commit(cwd: str | os.PathLike | None = None) -> str:
    """HEAD of the repository containing ``cwd``; "unknown" outside git or before a commit."""
    return _git("rev-parse", "HEAD", cwd=cwd) or "unknown"


def git_dirty(cwd: str | os.PathLike | None = None) -> bool | None:
    """Whether tracked files differ from HEAD (untracked files do not count); None outside git."""
    out = _git("status", "--porcelain", "--untracked-files=no", cwd=cwd)
    return None if out is None else bool(out)


def _code_files(part: str) -> list[Path]:
    path = PACKAGE_ROOT / part
    if path.is_file():
        return [path]
    if not path.is_dir():
        return []
    return sorted(f for f in path.rglob("*") if f.is_file() and "__pycache__" not in f.parts and f.suffix != ".pyc")


@functools.cache
def code_part_hash(part: str) -> str:
    """sha256 (16 hex digits) over the relative paths and bytes of one part of the package."""
    digest = hashlib.sha256()
    for f in _code_files(part):
        digest.update(f.relative_to(PACKAGE_ROOT).as_posix().encode("utf-8") + b"\0")
        digest.update(f.read_bytes() + b"\0")
    return digest.hexdigest()[:16]


def code_parts(chapter: str | None) -> dict[str, str]:
    """Hash of each part of the code a chapter's job runs: the shared parts and its package."""
    parts = list(SHARED_CODE) + ([chapter] if chapter else [])
    return {part: code_part_hash(part) for part in parts}


def code_hash(chapter: str | None) -> str:
    """One hash of all the code a chapter's job runs (see ``code_parts``)."""
    return hashlib.sha256(canonical_json(code_parts(chapter)).encode("utf-8")).hexdigest()[:16]


@functools.lru_cache(maxsize=256)
def _cached_digest(path: str, size: int, mtime_ns: int) -> str:
    return file_digest(path)


def file_sha256(path: str | os.PathLike) -> str:
    """SHA-256 of a file, computed once per (path, size, mtime) in this process."""
    st = os.stat(path)
    return _cached_digest(str(Path(path).resolve()), st.st_size, st.st_mtime_ns)


def input_hashes(inputs: Mapping[str, Iterable[str | os.PathLike]] | None) -> dict[str, dict[str, str]]:
    """{context: {path: sha256}} for the files a run read (context: "train", "model", ...)."""
    return {ctx: {str(p): file_sha256(p) for p in paths} for ctx, paths in (inputs or {}).items() if paths}


def run_provenance(
    chapter: str, params: Mapping, inputs: Mapping[str, Iterable[str | os.PathLike]] | None = None
) -> dict:
    """What a run's numbers depend on; ``mlflow_run_id`` is filled in once the run exists."""
    return {
        "git_commit": git_commit(),
        "git_dirty": git_dirty(),
        "code_hash": code_hash(chapter),
        "code_parts": code_parts(chapter),
        "config_hash": config_hash(params),
        "inputs": input_hashes(inputs),
        "mlflow_run_id": None,
    }


def evaluation_provenance(run, checkpoint_meta: Mapping | None, *, model=None) -> dict:
    """The records an eval.json carries: its own run's and its model's training run's (kept
    in the checkpoint), so a table cell traces to both, and the ``device`` the evaluated
    ``model`` ran on (``reap.core.device.evaluated_on``). Callers that pass no model compute
    on the CPU: a scripted baseline, or a model left where ``load_checkpoint`` maps it."""
    from reap.core.device import evaluated_on

    return {
        "provenance": getattr(run, "provenance", None),
        "train_provenance": (checkpoint_meta or {}).get("provenance"),
        "device": evaluated_on(model),
    }


# ---------------------------------------------------------------- tables ----------------


def _run_summary(prov: Mapping | None) -> dict | None:
    if not prov:
        return None
    keys = ("git_commit", "git_dirty", "code_hash", "code_parts", "config_hash", "inputs", "mlflow_run_id")
    return {k: prov.get(k) for k in keys}


def table_provenance(table: str, chapter: str, records: Sequence[Mapping]) -> dict:
    """Per row (variant) of a table, the runs behind its cells: the evaluation and the
    training of every seed, with their commits, code, config and data hashes.

    ``records`` are loaded eval.json files (``reap.core.tables.load_eval``, which keeps
    ``_path``).  A record made before provenance was recorded has ``eval_run`` None.
    """
    rows: dict[str, list[dict]] = {}
    for rec in records:
        eval_run = _run_summary(rec.get("provenance"))
        train_run = _run_summary(rec.get("train_provenance"))
        models = sorted((eval_run or {}).get("inputs", {}).get("model", {}))
        rows.setdefault(str(rec["variant"]), []).append(
            {
                "seed": rec.get("seed"),
                "eval": rec["_path"],
                "models": models,
                "eval_run": eval_run,
                "train_run": train_run,
            }
        )
    runs = [r for cell in rows.values() for entry in cell for r in (entry["eval_run"], entry["train_run"]) if r]
    commits = sorted({r["git_commit"] for r in runs})
    hashes = sorted({r["code_hash"] for r in runs})
    return {
        "table": table,
        "chapter": chapter,
        "rows": {k: sorted(v, key=lambda e: (e["seed"] is None, e["seed"])) for k, v in rows.items()},
        "commits": commits,
        "code_hashes": hashes,
        "any_dirty": any(bool(r.get("git_dirty")) for r in runs),
        "one_commit_and_code": len(commits) == 1 and len(hashes) == 1,
    }


def _differing_parts(run: Mapping, current: Mapping[str, str]) -> list[str]:
    parts = run.get("code_parts") or {}
    return sorted(p for p, h in current.items() if parts.get(p) != h)


def check_table(prov: Mapping, current_parts: Mapping[str, str] | None = None) -> dict:
    """Which of a table's results were made by code that differs from the current tree, and
    which checkpoints are gone; with the Snakemake targets that redo exactly those.

    A training made by other code forces its model (and so the evaluation after it); an
    evaluation alone made by other code forces its eval.json.  A result without provenance
    counts as stale: nothing says which code made it.
    """
    current = dict(current_parts or code_parts(prov["chapter"]))
    stale, missing, force, differing = [], [], [], set()
    for row, entries in prov["rows"].items():
        for entry in entries:
            eval_run, train_run = entry["eval_run"], entry["train_run"]
            for model in entry["models"]:
                if not os.path.exists(model):
                    missing.append(model)
            train_parts = _differing_parts(train_run, current) if train_run else ["unknown"]
            eval_parts = _differing_parts(eval_run, current) if eval_run else ["unknown"]
            if train_run is None and eval_run is not None and not entry["models"]:
                train_parts = []  # a row with no trained model (a scripted expert)
            if train_parts and entry["models"]:
                force += entry["models"]
            elif eval_parts or train_parts:
                force += _evaluation_jobs(entry["eval"])
            if train_parts or eval_parts:
                stale.append({"row": row, "seed": entry["seed"], "eval": entry["eval"]})
                differing.update(train_parts + eval_parts)
    force = sorted(dict.fromkeys(force))
    return {
        "stale": stale,
        "differing_parts": sorted(differing),
        "missing_checkpoints": sorted(dict.fromkeys(missing)),
        "rerun": f"snakemake --cores all --forcerun {' '.join(force)}" if force else None,
        "restore": ("snakemake --cores all --forcerun " + " ".join(sorted(dict.fromkeys(missing))))
        if missing
        else None,
    }


def _evaluation_jobs(eval_path: str) -> list[str]:
    """What reruns an evaluation: its rounds' records (reap.core.rounds; eval.json only merges
    them), or the eval.json itself where it has none."""
    rounds = sorted(Path(eval_path).parent.glob("rounds/round*.json"), key=lambda p: int(p.stem[5:] or 0))
    return [str(p) for p in rounds] or [eval_path]


def write_table_provenance(table: str, chapter: str, eval_paths: Sequence[str | os.PathLike], out) -> dict:
    """``<table>.provenance.json``: ``table_provenance`` of the eval.json files behind a table."""
    from reap.core.io import write_json_atomic
    from reap.core.tables import load_eval

    prov = table_provenance(table, chapter, [load_eval(p, required=("variant",)) for p in eval_paths])
    write_json_atomic(out, prov)
    return prov
