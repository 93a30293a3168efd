""".ci/changed_chapters.py: which chapters' smoke targets a change reruns in CI."""

from __future__ import annotations

import importlib.util
import subprocess

import pytest
import yaml

from reap.core import provenance

from conftest import PROFILES, REPO


def _load_script():
    spec = importlib.util.spec_from_file_location("changed_chapters", REPO / ".ci" / "changed_chapters.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


cc = _load_script()
ALL = list(cc.CHAPTERS)


def test_the_script_reads_the_chapters_and_shared_code_that_provenance_hashes():
    from reap.chapters import CHAPTERS

    assert cc.CHAPTERS == CHAPTERS
    assert cc.SHARED_CODE == provenance.SHARED_CODE
    for ch in CHAPTERS:
        assert set(provenance.code_parts(ch)) == {*cc.SHARED_CODE, ch}


def test_every_part_of_the_package_is_a_chapter_or_shared():
    """A new module outside the chapters must be added to provenance.SHARED_CODE (and so to
    the code hashes) or it would touch no chapter here."""
    entries = {p.name for p in (REPO / "src" / "reap").iterdir() if p.name != "__pycache__"}
    assert entries - {*cc.CHAPTERS, *cc.SHARED_CODE, "bundle"} == set()


@pytest.mark.parametrize(
    "path",
    [
        "src/reap/core/stats.py",
        "src/reap/sims/xarm/pick.py",
        "src/reap/__init__.py",
        "src/reap/chapters.py",
        "src/reap/cli.py",
        "src/reap/bundle/export.py",
        "Snakefile",
        "workflow/rules/common.smk",
        "workflow/rules/report.smk",
        "workflow/rules/bundle.smk",
        "workflow/schemas/config.schema.yaml",
        "profiles/slurm/config.yaml",
        "environment.lock",
        "pyproject.toml",
        ".ci/rerun_chapter.sh",
    ],
)
def test_shared_code_touches_every_chapter(path):
    assert cc.touched(["README.md", path], {}) == ALL


@pytest.mark.parametrize("ch", ["ch4", "ch5", "ch6", "ch7a", "ch7b"])
def test_a_chapters_own_files_touch_that_chapter_alone(ch):
    files = [f"src/reap/{ch}/train.py", f"workflow/rules/{ch}.smk", f"tests/{ch}/test_train.py"]
    for path in files:
        assert cc.touched([path], {}) == [ch], path
    assert cc.touched(["README.md", "tests/core/test_stats.py", "src/reap/core.txt"], {}) == []


def _edited(path, edit):
    before = yaml.safe_load(path.read_text())
    after = yaml.safe_load(path.read_text())
    edit(after)
    return {f"config/{path.name}": (before, after)}


@pytest.mark.parametrize("profile", sorted(PROFILES))
@pytest.mark.parametrize(
    "edit, expected",
    [
        (lambda c: c["ch6"]["train"].update(epochs=99), ["ch6"]),
        (lambda c: c["tune"]["ch5"].update(n_trials=99), ["ch5"]),
        (lambda c: c.update(seeds=[0, 1, 2, 3]), ALL),
        (lambda c: c.update(device="cuda"), ALL),
        (lambda c: c["tune"].update(storage="postgresql://db/x"), ALL),
        (lambda c: c["bundle"].update(parity_episodes=9), ALL),
        (lambda c: c.update(new_key=1), ALL),
        (lambda c: None, []),
    ],
)
def test_a_profiles_blocks_touch_their_chapter_and_its_other_keys_every_chapter(profile, edit, expected):
    path = PROFILES[profile]
    rel = f"config/{path.name}"
    assert cc.touched([rel], _edited(path, edit)) == expected
    assert cc.touched([rel], {rel: (None, {})}) == ALL  # a profile that does not parse


def test_changed_chapters_between_two_commits(tmp_path):
    def git(*args):
        subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@t", *args], cwd=tmp_path, check=True,
                       capture_output=True)  # fmt: skip

    def commit():
        git("add", "-A")
        git("commit", "-q", "-m", "c")
        return subprocess.run(["git", "rev-parse", "HEAD"], cwd=tmp_path, check=True, capture_output=True,
                              text=True).stdout.strip()  # fmt: skip

    (tmp_path / "config").mkdir()
    smoke = yaml.safe_load(PROFILES["smoke"].read_text())
    (tmp_path / "config" / "smoke.yaml").write_text(yaml.safe_dump(smoke))
    (tmp_path / "README.md").write_text("a\n")
    git("init", "-q")
    first = commit()
    (tmp_path / "README.md").write_text("b\n")
    smoke["ch7a"]["eval"]["episodes"] = 9
    (tmp_path / "config" / "smoke.yaml").write_text(yaml.safe_dump(smoke))
    second = commit()
    smoke["seeds"] = [0, 1]
    (tmp_path / "config" / "smoke.yaml").write_text(yaml.safe_dump(smoke))
    third = commit()
    assert cc.changed_chapters(first, second, cwd=tmp_path) == ["ch7a"]
    assert cc.changed_chapters(second, third, cwd=tmp_path) == ALL
