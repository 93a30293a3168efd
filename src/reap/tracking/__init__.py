"""Experiment tracking: every training or evaluation job is one MLflow run."""

from reap.tracking.mlflow_run import (
    RunHandle,
    config_hash,
    default_tracking_uri,
    flatten_params,
    git_commit,
    nested_under,
    tracked_run,
    tracking_uri,
)

__all__ = [
    "RunHandle",
    "config_hash",
    "default_tracking_uri",
    "flatten_params",
    "git_commit",
    "nested_under",
    "tracked_run",
    "tracking_uri",
]
