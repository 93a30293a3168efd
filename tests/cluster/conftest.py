"""The services of a multi-node run, started on this machine for the tests that need them:
a single-node SLURM cluster and a PostgreSQL server (.ci/services/*.sh)."""

from __future__ import annotations

import subprocess

import pytest

from conftest import REPO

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


@pytest.fixture(scope="session")
def slurm(tmp_path_factory):
    """SLURM_CONF of a running single-node cluster (slurmctld, slurmd, munged)."""
    workdir = tmp_path_factory.mktemp("slurm")
    try:
        yield start_service("slurm", workdir)
    finally:
        stop_service("slurm", workdir)


@pytest.fixture(scope="session")
def postgres(tmp_path_factory):
    """URL of a running PostgreSQL server with an empty database for the tests."""
    workdir = tmp_path_factory.mktemp("postgres")
    try:
        yield start_service("postgres", workdir)["POSTGRES_URL"]
    finally:
        stop_service("postgres", workdir)
