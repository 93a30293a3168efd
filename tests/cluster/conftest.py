"""The services of a multi-node run, started on this machine for the tests that need them:
a single-node SLURM cluster and a PostgreSQL server (.ci/services/*.sh)."""

from __future__ import annotations

import pytest

from conftest import start_service, stop_service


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
