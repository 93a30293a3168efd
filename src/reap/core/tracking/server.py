"""`reap mlflow-server`: one MLflow tracking server for jobs that run on many machines.

On one machine, jobs write to results/mlflow.db directly, each database access under a
file lock. That lock means nothing across the nodes of a cluster (flock on NFS is not to
be trusted, and SQLite over NFS corrupts), so there the jobs log over HTTP to one server,
which alone touches the database: set ``MLFLOW_TRACKING_URI=http://HOST:PORT`` where the
jobs run (reap.core.tracking uses no local lock for an http URI).

The server proxies artifacts (``--serve-artifacts``): jobs upload checkpoints and figures
over the same HTTP connection, so the nodes need no shared artifact folder.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

DEFAULT_BACKEND = "sqlite:///results/mlflow.db"  # the file local runs use: the UI shows both
DEFAULT_ARTIFACTS = "results/mlartifacts"


def server_command(
    *,
    backend_store_uri: str = DEFAULT_BACKEND,
    artifacts_destination: str = DEFAULT_ARTIFACTS,
    host: str = "127.0.0.1",
    port: int = 5000,
    workers: int = 2,
    extra: list[str] | None = None,
) -> list[str]:
    """The `mlflow server` command line (run by this interpreter, so the locked mlflow)."""
    if backend_store_uri.startswith("sqlite:///"):
        Path(backend_store_uri[len("sqlite:///") :]).parent.mkdir(parents=True, exist_ok=True)
    if "://" not in artifacts_destination:
        Path(artifacts_destination).mkdir(parents=True, exist_ok=True)
        artifacts_destination = str(Path(artifacts_destination).resolve())
    return [
        sys.executable,
        "-m",
        "mlflow",
        "server",
        "--backend-store-uri",
        backend_store_uri,
        "--artifacts-destination",
        artifacts_destination,
        "--serve-artifacts",
        "--host",
        host,
        "--port",
        str(port),
        "--workers",
        str(workers),
        *(extra or []),
    ]


def serve(**kwargs) -> None:
    """Become the server (exec): a scheduler's or a terminal's signal reaches it directly,
    and stopping this process stops the server and its workers."""
    command = server_command(**kwargs)
    print("mlflow server:", " ".join(command), file=sys.stderr, flush=True)
    # MLflow's server-side job runner (GenAI evaluation jobs) serves nothing reap logs and
    # would add a process per CPU; off unless asked for.
    env = {"MLFLOW_SERVER_ENABLE_JOB_EXECUTION": "false", **os.environ}
    os.execve(command[0], command, env)
