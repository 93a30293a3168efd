"""Shared test helpers: where the repository is, and how to run Snakemake on it."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SCHEMA = REPO / "workflow" / "schemas" / "config.schema.yaml"
PROFILES = {
    "smoke": REPO / "config" / "smoke.yaml",
    "default": REPO / "config" / "config.yaml",
    "paper": REPO / "config" / "paper.yaml",
}


def profile_config(name: str) -> dict:
    """A profile's file as the workflow reads it: less the variants it leaves out (null)."""
    import yaml

    from reap.chapters import VARIANT_MAPS
    from reap.core.config import drop_null_entries

    return drop_null_entries(yaml.safe_load(PROFILES[name].read_text()), VARIANT_MAPS)


def tool_env(path_prefix: str | os.PathLike | None = None) -> dict[str, str]:
    """Environment in which `snakemake` and `reap` resolve to this interpreter's install
    (or first to ``path_prefix``, e.g. a stand-in `reap`)."""
    env = dict(os.environ)
    dirs = [str(Path(sys.executable).parent)]
    if path_prefix is not None:
        dirs.insert(0, str(path_prefix))
    env["PATH"] = os.pathsep.join(dirs + [env.get("PATH", "")])
    env.pop("MLFLOW_TRACKING_URI", None)
    return env


def run_snakemake(
    *args: str,
    cwd: Path = REPO,
    timeout: float = 600,
    path_prefix: str | os.PathLike | None = None,
    env_extra: dict[str, str] | None = None,
) -> subprocess.CompletedProcess:
    """Run snakemake (with ``env_extra`` set beside tool_env's); the result's .stdout holds
    stdout and stderr together."""
    return subprocess.run(
        [sys.executable, "-m", "snakemake", *args],
        cwd=cwd,
        env={**tool_env(path_prefix), **(env_extra or {})},
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL,
        text=True,
        timeout=timeout,
    )


def copy_workflow(dst: Path) -> Path:
    """A copy of everything the workflow needs, so runs do not touch the checkout's results/."""
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info", ".snakemake", "results")
    for name in ("Snakefile", "workflow", "profiles", "config", "src", "environment.lock", "pyproject.toml"):
        src = REPO / name
        if src.is_dir():
            shutil.copytree(src, dst / name, ignore=ignore)
        else:
            shutil.copy2(src, dst / name)
    return dst


# The files whose module fixtures run a DAG, a cluster or trainings: minutes each, where most
# files take seconds (CI's durations, docs/notebook/2026-12-25-ci-time.md).  .ci/run hands files
# to its two pytest-xdist workers in collection order (--dist loadfile --no-loadscope-reorder);
# these go first, longest first, so that none of them starts last while the other worker idles.
SLOWEST_FILES = (
    "workflow/test_workflow.py",
    "ch7a/test_eval.py",
    "ch7a/test_data.py",
    "ch7b/test_pipeline.py",
    "cluster/test_slurm.py",
    "ch7b/test_data.py",
    "ch7a/test_policy.py",
    "ch6/test_envelope.py",
    "ch5/test_probe.py",
    "workflow/test_lost_checkpoints.py",
)


def pytest_collection_modifyitems(items) -> None:
    rank = {name: i for i, name in enumerate(SLOWEST_FILES)}
    tests = REPO / "tests"
    assert all((tests / name).is_file() for name in SLOWEST_FILES), "SLOWEST_FILES names a file that is gone"
    items.sort(key=lambda item: rank.get(item.path.relative_to(tests).as_posix(), len(rank)))  # stable


@pytest.fixture(scope="session")
def repo() -> Path:
    return REPO


@pytest.fixture
def snakemake():
    return run_snakemake


@pytest.fixture(scope="module")
def one_torch_thread():
    """torch on one thread for the tests of a module, restored afterwards."""
    import torch

    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="module")
def mlflow_uri(tmp_path_factory):
    """A fresh MLflow SQLite store for the tests of a module (MLFLOW_TRACKING_URI points at it)."""
    uri = f"sqlite:///{tmp_path_factory.mktemp('mlflow') / 'mlflow.db'}"
    mp = pytest.MonkeyPatch()
    mp.setenv("MLFLOW_TRACKING_URI", uri)
    yield uri
    mp.undo()


def job_counts(output: str) -> dict[str, int]:
    """The 'Job stats' table of a Snakemake run as {rule: count} ({} when it ran no job)."""
    counts: dict[str, int] = {}
    block = output.split("Job stats:", 1)[1] if "Job stats:" in output else ""
    for line in block.splitlines()[3:]:
        m = re.match(r"^(\S+)\s+(\d+)$", line.strip())
        if not m:
            break
        counts[m.group(1)] = int(m.group(2))
    return counts


# The services some tests need, started on this machine by .ci/services/<name>.sh.
SKIP = 3  # the scripts' exit status when the packages are missing and cannot be installed


def start_service(name: str, workdir) -> dict[str, str]:
    """Run `.ci/services/<name>.sh start <workdir>`; its KEY=VALUE lines on stdout."""
    script = REPO / ".ci" / "services" / f"{name}.sh"
    result = subprocess.run(
        ["bash", str(script), "start", str(workdir)], capture_output=True, text=True, stdin=subprocess.DEVNULL
    )
    if result.returncode == SKIP:
        pytest.skip(f"{name}: {result.stderr.strip()}")
    assert result.returncode == 0, f"{script} start failed:\n{result.stdout}\n{result.stderr}"
    return dict(line.split("=", 1) for line in result.stdout.splitlines() if "=" in line)


def stop_service(name: str, workdir) -> None:
    script = REPO / ".ci" / "services" / f"{name}.sh"
    subprocess.run(["bash", str(script), "stop", str(workdir)], check=False, stdin=subprocess.DEVNULL)
