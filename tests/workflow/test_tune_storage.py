"""tune.storage: checked before any job runs, handed to the tune jobs in their environment
(REAP_TUNE_STORAGE), never in their params or printed commands."""

from __future__ import annotations

import re

import pytest
import yaml

from reap.chapters import load_and_validate
from reap.core.config import ConfigError
from reap.core.tune.stage import STORAGE_ENV, tune_storage

from conftest import PROFILES, SCHEMA, copy_workflow, run_snakemake

SECRET_URL = "postgresql://reap:s3cret-pw@db.example:5432/optuna"


def _smoke_with_storage(url):
    config = yaml.safe_load(PROFILES["smoke"].read_text())
    config["tune"]["storage"] = url
    return config


@pytest.mark.parametrize("url", ["notadb://x", "mysql://u:s3cret-pw@h/db", "sqlite://relative.db", "optuna.db"])
def test_an_unsupported_storage_url_is_refused_by_key_without_echoing_it(url):
    with pytest.raises(ConfigError) as info:
        load_and_validate(_smoke_with_storage(url), SCHEMA)
    assert [e for e in info.value.errors if e.startswith("tune.storage: must match")], info.value.errors
    assert url not in str(info.value)  # a URL may carry a password


@pytest.mark.parametrize("url", [None, "sqlite:///results/optuna.db", SECRET_URL, "postgresql+psycopg2://h/db"])
def test_sqlite_and_postgresql_storages_are_accepted(url):
    assert load_and_validate(_smoke_with_storage(url), SCHEMA)["tune"]["storage"] == url


def test_a_tune_job_reads_its_storage_from_the_environment(monkeypatch, tmp_path):
    monkeypatch.delenv(STORAGE_ENV, raising=False)
    assert tune_storage({"results_dir": str(tmp_path)}) == f"sqlite:///{tmp_path.resolve() / 'optuna.db'}"
    monkeypatch.setenv(STORAGE_ENV, SECRET_URL)
    assert tune_storage({"results_dir": str(tmp_path)}) == SECRET_URL
    assert tune_storage({"storage": "sqlite:///x.db"}) == "sqlite:///x.db"  # a --tune JSON given by hand


def test_the_storage_is_in_no_tune_jobs_params_or_command(tmp_path):
    root = copy_workflow(tmp_path)
    override = tmp_path / "storage-override.yaml"
    override.write_text(yaml.safe_dump({"tune": {"storage": SECRET_URL}}))
    result = run_snakemake("-n", "-p", "--configfile", "config/smoke.yaml", str(override), cwd=root)
    assert result.returncode == 0, result.stdout[-3000:]
    commands = re.findall(r"reap ch\w+-tune .*", result.stdout)
    assert {c.split()[1] for c in commands} == {"ch4-tune", "ch5-tune", "ch6-tune", "ch7a-tune"}, commands
    assert all('"storage": null' in c for c in commands), commands  # as with a null tune.storage
    assert "s3cret-pw" not in result.stdout
