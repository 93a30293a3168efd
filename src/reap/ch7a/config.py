"""Chapter 7a's configuration: what the rules derive from ``config["ch7a"]`` and its cross-key checks."""

from __future__ import annotations

from collections.abc import Mapping

from reap.ch7a.tasks import TASKS


def ch7a_tasks(config: Mapping) -> list[str]:
    return list(config["ch7a"]["tasks"])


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
    return errors
