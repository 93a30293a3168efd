"""The chapters whose smoke targets a change must rerun, one per line.

A chapter is touched by its own code (src/reap/<chapter>/), rules
(workflow/rules/<chapter>.smk) and tests (tests/<chapter>/), and by its blocks of a config
profile (config/*.yaml: <chapter> and tune.<chapter>).  Shared code touches every chapter:
the parts of the package that every chapter's job runs (``SHARED_CODE`` of
src/reap/core/provenance.py, the same definition the recorded code hashes use) and the
deployment bundles (src/reap/bundle/), the Snakefile, every other file under workflow/ (the common, rounds,
report and bundle rules, the schema), the Snakemake profiles (profiles/), the lock, pyproject.toml and the CI
files that run the chapters; so does any other key of a config profile (seeds, device,
tune's own settings, bundle, ...).

The chapters (``CHAPTERS`` of src/reap/chapters.py) and the shared code are read from those
files without importing the package: this script runs with PyYAML alone.

    python .ci/changed_chapters.py BASE [HEAD]
"""

from __future__ import annotations

import ast
import subprocess
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "src/reap/"


def module_constant(path: str, name: str):
    """The literal assigned to ``name`` at the top level of the module at ``path``."""
    tree = ast.parse((ROOT / path).read_text(encoding="utf-8"), filename=path)
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == name for t in node.targets):
            return ast.literal_eval(node.value)
    raise LookupError(f"{path}: no top-level {name} = <literal>")


CHAPTERS = tuple(module_constant("src/reap/chapters.py", "CHAPTERS"))
SHARED_CODE = tuple(module_constant("src/reap/core/provenance.py", "SHARED_CODE"))
# Shared although no chapter's job runs it: the bundles are built from several chapters' models.
SHARED_PACKAGE = tuple(PACKAGE + part + ("" if part.endswith(".py") else "/") for part in (*SHARED_CODE, "bundle"))
SHARED_FILES = ("Snakefile", "environment.lock", "pyproject.toml", ".ci/changed_chapters.py",
                ".ci/rerun_chapter.sh", ".github/workflows/ci.yml")  # fmt: skip
PROFILES = "config/"


def chapter_of(path: str) -> str | None:
    """The chapter a file belongs to, or None."""
    for ch in CHAPTERS:
        if path.startswith((f"{PACKAGE}{ch}/", f"tests/{ch}/")) or path == f"workflow/rules/{ch}.smk":
            return ch
    return None


def is_shared(path: str) -> bool:
    """Whether a file (not a config profile) touches every chapter."""
    if chapter_of(path) is not None:
        return False
    return path.startswith((*SHARED_PACKAGE, "workflow/", "profiles/")) or path in SHARED_FILES


def is_profile(path: str) -> bool:
    return path.startswith(PROFILES) and path.endswith((".yaml", ".yml")) and "/" not in path[len(PROFILES) :]


def profile_chapters(before: Mapping | None, after: Mapping | None) -> set[str]:
    """The chapters that one profile's change touches (None: the file did not parse)."""
    if before is None or after is None:
        return set(CHAPTERS)
    own = set(CHAPTERS) | {"tune"}
    if any(before.get(k) != after.get(k) for k in (set(before) | set(after)) - own):
        return set(CHAPTERS)  # seeds, device, mlflow, cluster, bundle, ...
    tb, ta = before.get("tune") or {}, after.get("tune") or {}
    if any(tb.get(k) != ta.get(k) for k in (set(tb) | set(ta)) - set(CHAPTERS)):
        return set(CHAPTERS)  # tune's own settings: enabled, storage, seed, pruner, ...
    return {ch for ch in CHAPTERS if before.get(ch) != after.get(ch) or tb.get(ch) != ta.get(ch)}


def touched(files: Iterable[str], profiles: Mapping[str, tuple[Mapping | None, Mapping | None]]) -> list[str]:
    """The chapters ``files`` touch, in CHAPTERS order; ``profiles`` maps each changed
    config profile to its parsed (before, after) contents."""
    names: set[str] = set()
    for path in files:
        if is_profile(path):
            names |= profile_chapters(*profiles.get(path, (None, None)))
        elif is_shared(path):
            return list(CHAPTERS)
        elif (ch := chapter_of(path)) is not None:
            names.add(ch)
    return [ch for ch in CHAPTERS if ch in names]


def git(*args: str, cwd: str | Path | None = None) -> str:
    return subprocess.run(["git", *args], check=True, capture_output=True, text=True, cwd=cwd).stdout


def load_profile(commit: str, path: str, cwd: str | Path | None = None) -> dict | None:
    """A profile's contents at ``commit`` ({} where the file is absent, None where it does not parse)."""
    try:
        text = git("show", f"{commit}:{path}", cwd=cwd)
    except subprocess.CalledProcessError:
        return {}
    try:
        loaded = yaml.safe_load(text) or {}
    except yaml.YAMLError:
        return None
    return loaded if isinstance(loaded, dict) else None


def changed_chapters(base: str, head: str, cwd: str | Path | None = None) -> list[str]:
    files = git("diff", "--name-only", base, head, cwd=cwd).splitlines()
    profiles = {f: (load_profile(base, f, cwd), load_profile(head, f, cwd)) for f in files if is_profile(f)}
    return touched(files, profiles)


if __name__ == "__main__":
    print("\n".join(changed_chapters(sys.argv[1], sys.argv[2] if len(sys.argv) > 2 else "HEAD")))
