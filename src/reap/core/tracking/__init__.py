"""Experiment tracking: every training or evaluation job is one MLflow run."""

from reap.core.provenance import config_hash, git_commit
from reap.core.tracking.mlflow_run import (
    NoRun,
    RunHandle,
    default_tracking_uri,
    flatten_params,
    maybe_tracked_run,
    nested_under,
    tracked_run,
    tracking_uri,
)

__all__ = [
    "NoRun",
    "RunHandle",
    "config_hash",
    "default_tracking_uri",
    "flatten_params",
    "git_commit",
    "maybe_tracked_run",
    "nested_under",
    "tracked_run",
    "tracking_uri",
]
