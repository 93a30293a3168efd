"""Jobs log to an MLflow tracking server over HTTP, as cluster nodes do: `reap
mlflow-server` on 127.0.0.1, a chapter-4 training job pointed at it by
MLFLOW_TRACKING_URI, its run, metrics and artifacts read back through the server, and no
local database or lock written."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request

import pytest

from reap.ch4.train import train_variant

from ch4.test_train import SPEC, _write_shard


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    root = tmp_path_factory.mktemp("mlflow-server")
    port = _free_port()
    log = open(root / "server.log", "w")
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "reap.cli",
            "mlflow-server",
            "--backend-store-uri",
            f"sqlite:///{root / 'server.db'}",
            "--artifacts-destination",
            str(root / "artifacts"),
            "--port",
            str(port),
            "--workers",
            "1",
        ],
        stdout=log,
        stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL,
        start_new_session=True,  # the server's workers share its process group
    )
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 120
        while True:
            try:
                with urllib.request.urlopen(f"{url}/health", timeout=2) as response:
                    if response.status == 200:
                        break
            except OSError:
                pass
            assert proc.poll() is None, (root / "server.log").read_text()[-3000:]
            assert time.monotonic() < deadline, "the server did not answer /health in 120 s"
            time.sleep(0.5)
        yield url, root
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
        log.close()


def test_a_training_job_logs_its_run_and_artifacts_through_the_server(server, tmp_path, monkeypatch):
    from mlflow.tracking import MlflowClient

    url, root = server
    monkeypatch.setenv("MLFLOW_TRACKING_URI", url)
    monkeypatch.chdir(tmp_path)  # where a local store would appear (results/mlflow.db)
    shards = {
        "expert": [_write_shard(tmp_path / "e0.hdf5", 6, 10, "expert", 1)],
        "random": [_write_shard(tmp_path / "r0.hdf5", 4, 10, "random", 3)],
    }
    spec = {**SPEC, "train": {**SPEC["train"], "epochs": {"random_vae": 1, "expert_vae": 1, "joint": 2}}}
    out = train_variant("random_expert-partial-gray", spec, shards["random"], shards["expert"], 3, tmp_path / "run")

    client = MlflowClient(tracking_uri=url)
    run = client.get_run(out["run_id"])
    assert run.info.status == "FINISHED"
    assert (run.data.tags["chapter"], run.data.tags["job"]) == ("ch4", "train")
    assert len(client.get_metric_history(out["run_id"], "joint/val_bc_loss")) == 2
    # Artifacts went through the server's proxy into its destination folder.
    assert run.info.artifact_uri.startswith("mlflow-artifacts:")
    assert sorted(a.path for a in client.list_artifacts(out["run_id"])) == [
        "model.pt",
        "spec.json",
        "train_metrics.json",
    ]
    assert list((root / "artifacts").rglob("model.pt"))
    # Nothing local: no SQLite store and no lock file beside one.
    assert not (tmp_path / "results").exists(), list((tmp_path / "results").rglob("*"))
