"""reap.core.tracking: one MLflow run per job, with the agreed tags, safe under parallel jobs."""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from reap.core.tracking import config_hash, flatten_params, git_commit, tracked_run, tracking_uri
from reap.core.tracking.dblock import file_lock

SRC = str(Path(__file__).resolve().parents[2] / "src")


def _client(uri):
    from mlflow.tracking import MlflowClient

    return MlflowClient(tracking_uri=uri)


def _runs(uri, chapter="ch4"):
    c = _client(uri)
    exp = c.get_experiment_by_name(f"reap-{chapter}")
    return c, exp, c.search_runs([exp.experiment_id]) if exp else []


@pytest.fixture
def uri(tmp_path, monkeypatch):
    u = f"sqlite:///{tmp_path / 'db' / 'mlflow.db'}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", u)
    return u


def test_config_hash_is_canonical():
    a = {"train": {"lr": 0.001, "hidden": [64, 64]}, "observation": "gray"}
    b = {"observation": "gray", "train": {"hidden": [64, 64], "lr": 0.001}}
    h = config_hash(a)
    assert h == config_hash(b) and len(h) == 12 and int(h, 16) >= 0
    assert config_hash({**a, "observation": "depth"}) != h


def test_flatten_params():
    flat = flatten_params({"a": {"b": {"c": 1}}, "h": [1, 2], "s": "x", "f": True, "e": {}})
    assert flat == {"a.b.c": "1", "h": "[1, 2]", "s": "x", "f": "true", "e": "{}"}


def test_run_has_tags_params_metrics_artifacts(uri, tmp_path):
    params = {"observation": "gray", "train": {"lr": 0.01, "epochs": {"joint": 2}}}
    art = tmp_path / "model.pt"
    art.write_bytes(b"weights")
    with tracked_run(chapter="ch4", variant="random_expert-full-gray", seed=2, job="train", params=params) as run:
        run.log_metrics({"joint/val_bc_loss": 0.5}, step=1)
        run.log_metrics({"joint/val_bc_loss": 0.25}, step=2)
        run.log_artifact(art)
        run.log_dict({"k": 1}, "spec.json")
        run_id = run.run_id
    c, exp, runs = _runs(uri)
    assert [r.info.run_id for r in runs] == [run_id]
    r = runs[0]
    assert r.info.status == "FINISHED"
    tags = r.data.tags
    assert tags["chapter"] == "ch4" and tags["variant"] == "random_expert-full-gray"
    assert tags["seed"] == "2" and tags["job"] == "train"
    assert tags["config_hash"] == config_hash(params)
    assert tags["git_commit"] == git_commit()
    assert r.data.params == {"observation": "gray", "train.lr": "0.01", "train.epochs.joint": "2"}
    hist = c.get_metric_history(run_id, "joint/val_bc_loss")
    assert [(m.step, m.value) for m in hist] == [(1, 0.5), (2, 0.25)]
    names = sorted(a.path for a in c.list_artifacts(run_id))
    assert names == ["model.pt", "spec.json"]
    # artifacts sit beside the SQLite file, not in ./mlruns
    assert exp.artifact_location.startswith((tmp_path / "db" / "mlartifacts").as_uri())
    stored = Path(exp.artifact_location.removeprefix("file://")) / run_id / "artifacts"
    assert json.loads((stored / "spec.json").read_text()) == {"k": 1}
    assert (stored / "model.pt").read_bytes() == b"weights"


def test_failed_job_marks_run_failed_and_reraises(uri):
    class Boom(RuntimeError):
        pass

    with pytest.raises(Boom):
        with tracked_run(chapter="ch4", variant="v", seed=0, job="eval", params={}):
            raise Boom()

    class TrialPruned(Exception):  # same name as optuna's
        pass

    with pytest.raises(TrialPruned):
        with tracked_run(chapter="ch4", variant="v", seed=1, job="train", params={}):
            raise TrialPruned()
    _, _, runs = _runs(uri)
    status = {r.data.tags["seed"]: r.info.status for r in runs}
    assert status == {"0": "FAILED", "1": "KILLED"}


def test_default_uri_is_results_sqlite(tmp_path, monkeypatch):
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    monkeypatch.chdir(tmp_path)
    assert tracking_uri() == f"sqlite:///{tmp_path.resolve()}/results/mlflow.db"
    with tracked_run(chapter="ch5", variant="ConvVQDense", seed=0, job="train", params={"a": 1}) as run:
        run.log_dict({"a": 1}, "p.json")
    assert (tmp_path / "results" / "mlflow.db").is_file()
    assert (tmp_path / "results" / "mlartifacts" / "reap-ch5" / run.run_id / "artifacts" / "p.json").is_file()
    assert not (tmp_path / "mlruns").exists()
    _, exp, runs = _runs(tracking_uri(), chapter="ch5")
    assert exp.name == "reap-ch5" and len(runs) == 1


def test_git_commit(tmp_path):
    assert git_commit(tmp_path) == "unknown"
    env = {
        **os.environ,
        "GIT_AUTHOR_NAME": "t",
        "GIT_AUTHOR_EMAIL": "t@t",
        "GIT_COMMITTER_NAME": "t",
        "GIT_COMMITTER_EMAIL": "t@t",
    }
    subprocess.run(["git", "init", "-q"], cwd=tmp_path, check=True, env=env)
    assert git_commit(tmp_path) == "unknown"  # a repository without commits
    subprocess.run(["git", "commit", "-q", "--allow-empty", "-m", "x"], cwd=tmp_path, check=True, env=env)
    sha = subprocess.run(
        ["git", "rev-parse", "HEAD"], cwd=tmp_path, capture_output=True, text=True, check=True
    ).stdout.strip()
    assert git_commit(tmp_path) == sha and len(sha) == 40


def test_file_lock_excludes_other_processes(tmp_path):
    lock = tmp_path / "x.lock"
    probe = textwrap.dedent(f"""
        import fcntl, sys
        with open({str(lock)!r}, "a+") as fh:
            try:
                fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                sys.exit(3)
        sys.exit(0)
    """)
    with file_lock(lock):
        with file_lock(lock):  # re-entrant in the same thread
            assert subprocess.run([sys.executable, "-c", probe]).returncode == 3
    assert subprocess.run([sys.executable, "-c", probe]).returncode == 0


def test_parallel_jobs_share_one_fresh_database(tmp_path):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    job = textwrap.dedent("""
        import sys
        from reap.core.tracking import tracked_run
        seed = int(sys.argv[1])
        with tracked_run(chapter="ch4", variant="v", seed=seed, job="train", params={"s": seed}) as run:
            for step in range(15):
                run.log_metrics({"loss": 1.0 / (step + 1)}, step=step)
    """)
    env = {**os.environ, "MLFLOW_TRACKING_URI": uri, "PYTHONPATH": SRC}
    procs = [
        subprocess.Popen([sys.executable, "-c", job, str(s)], env=env, stderr=subprocess.PIPE, text=True)
        for s in range(3)
    ]
    errors = [p.communicate()[1] for p in procs]
    assert [p.returncode for p in procs] == [0, 0, 0], errors
    c, _, runs = _runs(uri)
    assert sorted(r.data.tags["seed"] for r in runs) == ["0", "1", "2"]
    for r in runs:
        assert r.info.status == "FINISHED"
        assert len(c.get_metric_history(r.info.run_id, "loss")) == 15


def test_a_job_stopped_by_sigterm_ends_its_run_killed(uri, tmp_path):
    # Snakemake cancels a job with SIGTERM; by default that ends the process on the spot
    # and leaves its MLflow run RUNNING for ever.
    import signal
    import time

    ready = tmp_path / "ready"
    script = textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {SRC!r})
        from reap.cli import stop_on_sigterm
        from reap.core.tracking import tracked_run
        stop_on_sigterm()
        with tracked_run(chapter="ch4", variant="v", seed=0, job="train", params={{}}):
            open({str(ready)!r}, "w").close()
            time.sleep(60)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], env={**os.environ, "MLFLOW_TRACKING_URI": uri})
    deadline = time.time() + 60
    while not ready.exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.1)
    assert ready.exists(), "the job never opened its run"
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=60) != 0
    _, _, runs = _runs(uri)
    assert [r.info.status for r in runs] == ["KILLED"]


def test_checkpoints_are_kept_for_trained_models_not_for_tuning_trials(uri, tmp_path):
    from reap.core.tracking import nested_under

    model = tmp_path / "model.pt"
    model.write_bytes(b"weights" * 1000)
    with tracked_run(chapter="ch4", variant="v", seed=0, job="tune", params={}) as study:
        with nested_under(study.run_id, {"job": "tune-trial", "trial": "0"}):
            with tracked_run(chapter="ch4", variant="v", seed=0, job="train", params={}) as trial:
                trial.log_checkpoint(model)
                trial.log_artifact(tmp_path / "model.pt", "kept-on-purpose")
    with tracked_run(chapter="ch4", variant="v", seed=0, job="train", params={}) as final:
        final.log_checkpoint(model)
    client = _client(uri)
    assert [a.path for a in client.list_artifacts(trial.run_id)] == ["kept-on-purpose"]
    assert [a.path for a in client.list_artifacts(final.run_id)] == ["model.pt"]


def _killed_job(uri, tmp_path, job: dict, child_job: str | None = None) -> None:
    """A job's process killed with SIGKILL while its run (and a child run) is open: both stay RUNNING."""
    import signal
    import time

    ready = tmp_path / "ready"
    ready.unlink(missing_ok=True)
    child = (
        f"with nested_under(run.run_id, {{'job': 'tune-trial', 'trial': '0'}}), "
        f"tracked_run(**{{**{job!r}, 'job': {child_job!r}}}):"
        if child_job
        else "if True:"
    )
    script = textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {SRC!r})
        from reap.core.tracking import nested_under, tracked_run
        with tracked_run(**{job!r}) as run:
            {child}
                open({str(ready)!r}, "w").close()
                time.sleep(60)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], env={**os.environ, "MLFLOW_TRACKING_URI": uri})
    deadline = time.time() + 60
    while not ready.exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.1)
    assert ready.exists(), "the job never opened its runs"
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)


def test_a_rerun_job_is_its_jobs_one_current_run(uri, tmp_path):
    # a killed process leaves its run RUNNING (with a RUNNING child: a killed study's trial);
    # a job killed after its run ended leaves it FINISHED; the rerun is the one current run
    import mlflow

    job = {"chapter": "ch4", "variant": "v", "seed": 0, "job": "tune", "params": {"n_trials": 2}}
    c = _client(uri)
    with tracked_run(**job) as first:
        pass
    with tracked_run(**job) as second:  # the same job again: its FINISHED first run is superseded
        pass
    _killed_job(uri, tmp_path, job, child_job="train")
    left = {r.info.run_name: r for r in c.search_runs([c.get_experiment_by_name("reap-ch4").experiment_id],
                                                      filter_string="attributes.status = 'RUNNING'")}  # fmt: skip
    assert len(left) == 2
    with tracked_run(**job) as third:
        for run in left.values():
            assert c.get_run(run.info.run_id).info.status == "KILLED"
            assert c.get_run(run.info.run_id).data.tags["reap.superseded_by"] == third.run_id
    with tracked_run(**{**job, "tags": {"round": 1}}) as other_round:  # another round: another job
        pass
    current = mlflow.search_runs(
        experiment_names=["reap-ch4"], filter_string="tags.`reap.current` = 'true'", output_format="list"
    )
    assert sorted(r.info.run_id for r in current) == sorted([third.run_id, other_round.run_id])
    tags = {r: c.get_run(r).data.tags for r in (first.run_id, second.run_id)}
    assert tags[first.run_id]["reap.superseded_by"] == second.run_id
    assert tags[second.run_id]["reap.superseded_by"] == third.run_id and tags[second.run_id]["reap.current"] == "false"
    assert c.get_run(other_round.run_id).data.tags["reap.job_key"] == "v-seed0-tune/round=1"
