"""README's results-at-a-glance block is generated (reap.core.glance), and the block README
carries is the one its archived findings.json gives."""

import json
from pathlib import Path

import pytest

from reap.core import glance

REPO = Path(__file__).resolve().parents[2]
ROWS = [
    {"id": "1", "chapter": "ch4", "claim": "Pre-training helps", "compared": ["a", "b"], "verdict": "holds",
     "thesis_effect": 0.2, "effect": 0.1, "ci_low": 0.02, "ci_high": 0.18, "design": "sequential", "n_scenes": 60},
    {"id": "4.z", "chapter": "ch6", "claim": "Mostly z", "compared": ["c"], "verdict": "unresolved",
     "thesis_effect": None, "effect": 0.1, "share": 0.6, "ci_low": -0.1, "ci_high": 0.3},
    {"id": "5", "chapter": "ch7a", "claim": "Costs little", "compared": ["x", "y"], "verdict": "not_run",
     "thesis_effect": None, "effect": None, "note": "not evaluated: x"},
]  # fmt: skip


def test_a_block_has_one_row_per_finding_and_names_its_run(tmp_path):
    block = glance.glance_block(ROWS, commit="abc1234", date="2026-12-24", profile="default", archive="x/f.json")
    assert block.startswith(glance.BEGIN) and block.rstrip().endswith(glance.END)
    assert "| 1 | [Pre-training helps](docs/chapters/ch4.md) | a vs b | +20 pp | +10 pp [+2 pp, +18 pp] |" in block
    assert "**holds (sequential, 60 scenes)**" in block and "share 0.60 [0.40, 0.80]" in block
    assert "not evaluated: x" in block and "Verdicts: 1 holds, 1 not_run, 1 unresolved." in block
    assert glance.stamp(block) == {"commit": "abc1234", "date": "2026-12-24", "archive": "x/f.json"}
    readme = tmp_path / "README.md"
    readme.write_text(
        f"# t\n\nbefore\n\n{glance.glance_block([], commit='0', date='2026-01-01', profile='s', archive='y/findings.json')}\nafter\n"
    )
    glance.splice(readme, block)
    text = readme.read_text()
    assert glance.readme_block(text) == block and text.startswith("# t\n\nbefore") and text.endswith("after\n")


def test_readmes_block_is_what_its_archived_findings_give():
    text = (REPO / "README.md").read_text(encoding="utf-8")
    block = glance.readme_block(text)
    run = glance.stamp(block)
    if run is None:  # no run quoted: then none may be archived that README should quote
        assert block == glance.no_run_block()
        assert glance.archived_findings(REPO / "docs" / "runs") == []
        return
    findings = glance.load_findings(REPO / run["archive"])
    profile = block.splitlines()[1].split("(profile ", 1)[1].split(";", 1)[0]
    assert glance.glance_block(findings, commit=run["commit"], date=run["date"], profile=profile,
                               archive=run["archive"]) == block  # fmt: skip
    assert glance.BEGIN in "\n".join(text.splitlines()[:60])  # a newcomer meets the verdicts first


def test_the_block_of_no_run_names_none():
    block = glance.no_run_block()
    assert glance.stamp(block) is None and glance.readme_block(f"# t\n\n{block}after\n") == block


def test_a_readme_without_the_block_is_named():
    with pytest.raises(ValueError, match="results-at-a-glance"):
        glance.readme_block("# nothing here\n")
    json.dumps(ROWS)
