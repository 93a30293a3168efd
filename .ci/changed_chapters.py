"""The chapters whose smoke targets a change must rerun, one per line: those whose code,
rules or tests the diff between two commits touches, or whose block of
config/smoke.yaml it changes.  Shared code (src/reap/core, the simulators, the Snakefile,
the common rules, the schema, the lock) names every chapter.

    python .ci/changed_chapters.py BASE [HEAD]
"""

from __future__ import annotations

import subprocess
import sys

import yaml

CHAPTERS = ("ch4", "ch5", "ch6", "ch7a", "ch7b")
SHARED = ("src/reap/core/", "src/reap/sims/", "Snakefile", "workflow/rules/common.smk", "workflow/schemas/",
          "environment.lock", "pyproject.toml")  # fmt: skip


def git(*args: str) -> str:
    return subprocess.run(["git", *args], check=True, capture_output=True, text=True).stdout


def smoke_config(commit: str) -> dict:
    try:
        return yaml.safe_load(git("show", f"{commit}:config/smoke.yaml")) or {}
    except subprocess.CalledProcessError:
        return {}


def changed_chapters(base: str, head: str) -> list[str]:
    files = git("diff", "--name-only", base, head).split()
    if any(f.startswith(SHARED) for f in files):
        return list(CHAPTERS)
    before, after = smoke_config(base), smoke_config(head)
    tuned = lambda cfg, ch: (cfg.get("tune") or {}).get(ch)  # noqa: E731 - a chapter's tuning block
    return [
        ch
        for ch in CHAPTERS
        if any(f.startswith((f"src/reap/{ch}/", f"workflow/rules/{ch}.smk", f"tests/{ch}/")) for f in files)
        or before.get(ch) != after.get(ch)
        or tuned(before, ch) != tuned(after, ch)
    ]


if __name__ == "__main__":
    print("\n".join(changed_chapters(sys.argv[1], sys.argv[2] if len(sys.argv) > 2 else "HEAD")))
