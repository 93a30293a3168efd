"""The package layout README promises: a chapter imports reap.core and reap.sims, never another
chapter, and reap.core and reap.sims import no chapter."""

import ast
import re
from pathlib import Path

SRC = Path(__file__).resolve().parents[2] / "src" / "reap"
CHAPTER = re.compile(r"^reap\.(ch\d+[a-z]?)(\.|$)")


def _imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
        elif isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
    return names


def test_chapters_import_no_other_chapter_and_the_shared_packages_no_chapter():
    offences = []
    for path in sorted(SRC.rglob("*.py")):
        package = path.relative_to(SRC).parts[0]
        for name in _imports(path):
            m = CHAPTER.match(name)
            if not m:
                continue
            if package in ("core", "sims") or (re.fullmatch(r"ch\d+[a-z]?", package) and m.group(1) != package):
                offences.append(f"{path.relative_to(SRC)} imports {name}")
    assert not offences, offences
