"""Cleanup that fails while an error propagates is logged; the original error is the one raised."""

from __future__ import annotations

import logging

import pytest

from reap.core.tracking import tracked_run
from reap.core.tune.storage import storage_lock


class _Connection:
    def __init__(self):
        self.statements = []

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def execute(self, statement, params):
        self.statements.append(str(statement))
        if "unlock" in str(statement):
            raise ConnectionError("server closed the connection unexpectedly")


@pytest.fixture
def broken_unlock(monkeypatch):
    """A PostgreSQL engine whose advisory unlock fails (the connection lost meanwhile)."""
    import sqlalchemy

    connection = _Connection()
    engine = type("Engine", (), {"connect": lambda self: connection, "dispose": lambda self: None})()
    monkeypatch.setattr(sqlalchemy, "create_engine", lambda *a, **k: engine)
    return connection


def test_a_failed_unlock_does_not_hide_the_error_raised_under_the_lock(broken_unlock, caplog):
    with caplog.at_level(logging.ERROR, logger="reap.core.tune.storage"):
        with pytest.raises(ValueError, match="the proposal failed"):
            with storage_lock("postgresql://u:p@db/optuna", "study-s"):
                raise ValueError("the proposal failed")
    assert any("unlock" in s for s in broken_unlock.statements)  # it was tried
    assert "releasing the proposal lock failed" in caplog.text and "server closed" in caplog.text
    with pytest.raises(ConnectionError):  # with nothing else to report, the unlock's own error
        with storage_lock("postgresql://u:p@db/optuna", "study-s"):
            pass


@pytest.fixture
def broken_termination(monkeypatch, mlflow_uri):
    from mlflow.tracking import MlflowClient

    def set_terminated(self, run_id, status=None, end_time=None):
        raise RuntimeError("tracking store unreachable")

    monkeypatch.setattr(MlflowClient, "set_terminated", set_terminated)


def test_a_failed_run_termination_does_not_hide_the_jobs_error(broken_termination, caplog):
    with caplog.at_level(logging.ERROR, logger="reap.core.tracking.mlflow_run"):
        with pytest.raises(ValueError, match="training diverged"):
            with tracked_run(chapter="ch4", variant="v", seed=0, job="train", params={"lr": 1}):
                raise ValueError("training diverged")
    assert "marking it FAILED failed" in caplog.text and "tracking store unreachable" in caplog.text
    with pytest.raises(RuntimeError, match="tracking store unreachable"):  # nothing else to report
        with tracked_run(chapter="ch4", variant="v", seed=0, job="train", params={"lr": 1}):
            pass
