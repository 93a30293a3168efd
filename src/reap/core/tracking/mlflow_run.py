"""``tracked_run``: one MLflow run per job, safe under parallel Snakemake jobs.

Where runs go: ``MLFLOW_TRACKING_URI`` when set, else ``sqlite:///<cwd>/results/mlflow.db``.
For any SQLite backend the artifacts live beside the database in ``mlartifacts/<experiment>``
(so the default is ``results/mlartifacts``) instead of MLflow's ``./mlruns`` fallback, and
every DB access is serialised by a flock on ``<db>.lock``.  One experiment per chapter,
named ``reap-<chapter>``.  Every run carries the tags chapter, variant, seed, job,
git_commit, git_dirty, code_hash and config_hash, so runs can be grouped across seeds (same
config_hash) and traced to the code that produced them, and logs the files it read as
dataset inputs.

One current run per job.  A job's runs share the tag ``reap.job_key`` (its run name, and the
trial of a tuning trial).  A job killed outright (SIGKILL, a lost node) leaves its run
RUNNING; one killed after its run ended but before Snakemake recorded its outputs leaves it
FINISHED; either way the rerun makes a second run of the same job.  So when a job's run
opens, earlier runs of the job still RUNNING are ended KILLED (with their RUNNING children,
a killed study's trials), and when it finishes, it alone carries ``reap.current = true``:
every earlier run of the job is tagged ``reap.current = false`` and ``reap.superseded_by``
with its run id.  ``mlflow.search_runs(filter_string="tags.`reap.current` = 'true'")`` (or the
same filter in the UI) shows the runs that made today's outputs.
"""

from __future__ import annotations

import contextlib
import contextvars
import json
import logging
import os
import time
import types
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path

from reap.core.provenance import run_provenance
from reap.core.tracking.dblock import file_lock

log = logging.getLogger(__name__)

# No telemetry (the machines running this are often offline) and no INFO chatter on DB
# creation; set before mlflow is first imported.
os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
os.environ.setdefault("DO_NOT_TRACK", "1")

# Tags that every run opened inside `nested_under` receives (parent run, job override).
_AMBIENT_TAGS: contextvars.ContextVar[Mapping] = contextvars.ContextVar(
    "reap_ambient_tags", default=types.MappingProxyType({})
)

_PARAM_VALUE_MAX = 6000  # MLflow's limit on a parameter value
JOB_KEY, CURRENT, SUPERSEDED_BY = "reap.job_key", "reap.current", "reap.superseded_by"
_BATCH_MAX = 100  # MLflow's limit on params / metrics per log_batch call


def default_tracking_uri(cwd: str | os.PathLike | None = None) -> str:
    db = Path(cwd or os.getcwd()).resolve() / "results" / "mlflow.db"
    return f"sqlite:///{db}"


def tracking_uri() -> str:
    """The URI in use: MLFLOW_TRACKING_URI if set, else the project's SQLite file."""
    return os.environ.get("MLFLOW_TRACKING_URI") or default_tracking_uri()


def sqlite_path(uri: str) -> Path | None:
    """Filesystem path of a ``sqlite:///`` URI (relative paths against cwd), else None."""
    prefix = "sqlite:///"
    if not uri.startswith(prefix):
        return None
    return Path(uri[len(prefix) :].split("?", 1)[0]).resolve()


def flatten_params(d: dict, prefix: str = "") -> dict[str, str]:
    """Nested dict -> {"a.b.c": str(value)}; lists become JSON so they stay readable."""
    flat: dict[str, str] = {}
    for key, value in d.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict) and value:
            flat.update(flatten_params(value, prefix=f"{name}."))
        else:
            text = value if isinstance(value, str) else json.dumps(value, default=str)
            flat[name] = text[:_PARAM_VALUE_MAX]
    return flat


def _quiet_mlflow() -> None:
    for name in ("mlflow.store.db.utils", "alembic", "alembic.runtime.migration"):
        logging.getLogger(name).setLevel(logging.WARNING)


def _chunks(items: list, n: int = _BATCH_MAX):
    for i in range(0, len(items), n):
        yield items[i : i + n]


class RunHandle:
    """Thin, lock-aware wrapper over MlflowClient calls for a single run."""

    def __init__(
        self, client, run_id: str, experiment_id: str, uri: str, lock_path, *, artifact_uri: str = "", job: str = ""
    ):
        self.client = client
        self.run_id = run_id
        self.experiment_id = experiment_id
        self.tracking_uri = uri
        self._lock = lock_path
        self._artifact_uri = artifact_uri
        self.job = job
        self.provenance: dict | None = None  # set by tracked_run (reap.core.provenance)

    def log_metrics(self, metrics: dict[str, float], step: int | None = None) -> None:
        from mlflow.entities import Metric

        now = int(time.time() * 1000)
        entries = [Metric(k, float(v), now, int(step or 0)) for k, v in metrics.items()]
        with file_lock(self._lock):
            for chunk in _chunks(entries):
                self.client.log_batch(self.run_id, metrics=chunk)

    def log_params(self, params: dict) -> None:
        from mlflow.entities import Param

        entries = [Param(k, v) for k, v in flatten_params(params).items()]
        with file_lock(self._lock):
            for chunk in _chunks(entries):
                self.client.log_batch(self.run_id, params=chunk)

    def set_tags(self, tags: dict) -> None:
        from mlflow.entities import RunTag

        entries = [RunTag(k, str(v)) for k, v in tags.items()]
        with file_lock(self._lock):
            self.client.log_batch(self.run_id, tags=entries)

    def log_artifact(self, path: str | os.PathLike, artifact_path: str | None = None) -> None:
        """Copy a file into the run's artifact store.  The copy touches no database, so it
        runs outside the lock: a large file does not hold up every other job's logging."""
        if self._artifact_uri:
            from mlflow.store.artifact.artifact_repository_registry import get_artifact_repository

            get_artifact_repository(self._artifact_uri).log_artifact(str(path), artifact_path)
            return
        with file_lock(self._lock):
            self.client.log_artifact(self.run_id, str(path), artifact_path)

    def log_checkpoint(self, path: str | os.PathLike) -> None:
        """A trained model's checkpoint as an artifact, except in a tuning trial: there it is
        scratch (the study keeps each trial's parameters and score), and copying every
        trial's weights would grow the artifact store without bound."""
        if self.job != "tune-trial":
            self.log_artifact(path)

    def log_dict(self, dictionary: dict, name: str) -> None:
        with file_lock(self._lock):
            self.client.log_dict(self.run_id, dictionary, name)


def _experiment_id(client, name: str, db: Path | None) -> str:
    exp = client.get_experiment_by_name(name)
    if exp is not None:
        return exp.experiment_id
    from mlflow.exceptions import MlflowException

    location = (db.parent / "mlartifacts" / name).as_uri() if db is not None else None
    try:
        return client.create_experiment(name, artifact_location=location)
    except MlflowException as error:
        # Two jobs on a tracking server (no shared lock) can both find the experiment
        # missing; the second to create it reads the first one's.
        if error.error_code != "RESOURCE_ALREADY_EXISTS":
            raise
        return client.get_experiment_by_name(name).experiment_id


@contextlib.contextmanager
def nested_under(parent_run_id: str | None, tags: dict | None = None) -> Iterator[None]:
    """Runs opened inside this block become children of `parent_run_id` in the MLflow UI.

    Used by tuning: each Optuna trial's training run nests under its study's run, with
    extra tags (``job``, ``trial``) overriding the job's own.
    """
    extra = dict(tags or {})
    if parent_run_id:
        extra["mlflow.parentRunId"] = parent_run_id
    token = _AMBIENT_TAGS.set({**_AMBIENT_TAGS.get(), **extra})
    try:
        yield
    finally:
        _AMBIENT_TAGS.reset(token)


@contextlib.contextmanager
def tracked_run(
    *,
    chapter: str,
    variant: str,
    seed: int,
    job: str,
    params: dict,
    run_name: str | None = None,
    inputs: Mapping[str, Iterable[str | os.PathLike]] | None = None,
    tags: Mapping[str, object] | None = None,
) -> Iterator[RunHandle]:
    """Open one MLflow run, log ``params`` (flattened) and the standard tags, yield a handle.

    ``tags`` are the job's own beside the standard ones (an evaluation round's ``round``);
    they are part of its job key, so each round is a job of its own.

    ``inputs`` maps a context ("train", "model", ...) to the files the job reads: their
    sha256 goes into ``handle.provenance`` (see reap.core.provenance) and each file is
    logged as an MLflow dataset input, so the UI's Datasets column shows what a run read.
    The run ends FINISHED on success, KILLED on interruption or an Optuna prune
    (``TrialPruned``), FAILED on any other exception, which is re-raised.
    """
    _quiet_mlflow()
    from mlflow.entities import Param, RunStatus
    from mlflow.tracking import MlflowClient

    uri = tracking_uri()
    db = sqlite_path(uri)
    lock = None
    if db is not None:
        db.parent.mkdir(parents=True, exist_ok=True)
        lock = db.with_name(db.name + ".lock")
    provenance = run_provenance(chapter, params, inputs)
    own = {k: str(v) for k, v in (tags or {}).items()}
    tags = {
        "chapter": chapter,
        "variant": variant,
        "seed": str(seed),
        "job": job,
        "git_commit": provenance["git_commit"],
        "git_dirty": str(provenance["git_dirty"]),
        "code_hash": provenance["code_hash"],
        "config_hash": provenance["config_hash"],
    }
    if tags["git_commit"] != "unknown":
        tags["mlflow.source.git.commit"] = tags["git_commit"]
    tags.update(own)
    tags.update(_AMBIENT_TAGS.get())
    name = run_name or f"{variant}-seed{seed}-{job}"
    tags[JOB_KEY] = job_key(name, tags)
    tags[CURRENT] = "false"  # until it finishes
    with file_lock(lock):
        client = MlflowClient(tracking_uri=uri)
        exp_id = _experiment_id(client, f"reap-{chapter}", db)
        run = client.create_run(exp_id, tags=tags, run_name=name)
        _end_left_running(client, exp_id, tags[JOB_KEY], run.info.run_id)
        entries = [Param(k, v) for k, v in flatten_params(params).items()]
        for chunk in _chunks(entries):
            client.log_batch(run.info.run_id, params=chunk)
        if provenance["inputs"]:
            client.log_inputs(run.info.run_id, datasets=_dataset_inputs(provenance["inputs"]))
    handle = RunHandle(client, run.info.run_id, exp_id, uri, lock, artifact_uri=run.info.artifact_uri, job=tags["job"])
    handle.provenance = {**provenance, "mlflow_run_id": run.info.run_id}

    def terminate(status: str) -> None:
        with file_lock(lock):
            if status == RunStatus.to_string(RunStatus.FINISHED):
                _supersede_earlier(client, exp_id, tags[JOB_KEY], run.info.run_id)
            client.set_terminated(run.info.run_id, status=status)

    try:
        yield handle
    except BaseException as exc:
        pruned = type(exc).__name__ == "TrialPruned" or isinstance(exc, KeyboardInterrupt)
        status = RunStatus.to_string(RunStatus.KILLED if pruned else RunStatus.FAILED)
        try:  # a failure to record the run's end must not hide why the run failed
            terminate(status)
        except Exception:
            log.exception("MLflow run %s: marking it %s failed; the job's own error follows", run.info.run_id, status)
        raise
    terminate(RunStatus.to_string(RunStatus.FINISHED))


def job_key(run_name: str, tags: Mapping[str, str]) -> str:
    """What names one job among a chapter's runs: its run name, and the trial of a tuning
    trial (a study's trials share their run name) and an evaluation's round."""
    extra = [f"{k}={tags[k]}" for k in ("trial", "round") if k in tags]
    return "/".join([run_name, *extra])


def _same_job(client, experiment_id: str, key: str, **where: str) -> list:
    quoted = key.replace("'", "\\'")
    clauses = [f"tags.`{JOB_KEY}` = '{quoted}'", *(f"{k} = '{v}'" for k, v in where.items())]
    return client.search_runs([experiment_id], filter_string=" and ".join(clauses), max_results=1000)


def _end_left_running(client, experiment_id: str, key: str, new_run_id: str) -> None:
    """End KILLED the runs of this job a killed process left RUNNING, and their RUNNING
    children (a killed study's trials), each tagged as superseded by the new run."""
    from mlflow.entities import RunStatus

    killed = RunStatus.to_string(RunStatus.KILLED)
    for old in _same_job(client, experiment_id, key, **{"attributes.status": "RUNNING"}):
        if old.info.run_id == new_run_id:
            continue
        children = client.search_runs(
            [experiment_id],
            filter_string=f"tags.`mlflow.parentRunId` = '{old.info.run_id}' and attributes.status = 'RUNNING'",
        )
        for run in (*children, old):
            client.set_tag(run.info.run_id, SUPERSEDED_BY, new_run_id)
            client.set_tag(run.info.run_id, CURRENT, "false")
            client.set_terminated(run.info.run_id, status=killed)


def _supersede_earlier(client, experiment_id: str, key: str, new_run_id: str) -> None:
    """The finished run is its job's current one: the earlier current runs of the job no longer are."""
    for old in _same_job(client, experiment_id, key, **{f"tags.`{CURRENT}`": "true"}):
        if old.info.run_id != new_run_id:
            client.set_tag(old.info.run_id, CURRENT, "false")
            client.set_tag(old.info.run_id, SUPERSEDED_BY, new_run_id)
    client.set_tag(new_run_id, CURRENT, "true")


def _dataset_inputs(inputs: Mapping[str, Mapping[str, str]]) -> list:
    """MLflow dataset inputs for files: named by file, identified by their sha256, tagged
    with the context they were read in."""
    from mlflow.entities import Dataset, DatasetInput, InputTag

    out = []
    for context, files in inputs.items():
        for path, sha in files.items():
            dataset = Dataset(
                name=Path(path).name,
                digest=sha[:32],  # MLflow stores at most 36 characters of a digest
                source_type="local",
                source=json.dumps({"uri": Path(path).resolve().as_uri()}),
                profile=json.dumps({"sha256": sha, "bytes": os.path.getsize(path)}),
            )
            out.append(DatasetInput(dataset, tags=[InputTag("mlflow.data.context", context)]))
    return out


class NoRun:
    """Stands in for a run handle when tracking is switched off: records nothing, but still
    knows the provenance of what it stands in for."""

    run_id = None

    def __init__(self, provenance: dict | None = None):
        self.provenance = provenance

    def log_metrics(self, *a, **k): ...
    def log_params(self, *a, **k): ...
    def log_artifact(self, *a, **k): ...
    def log_checkpoint(self, *a, **k): ...
    def log_dict(self, *a, **k): ...
    def set_tags(self, *a, **k): ...


def maybe_tracked_run(track: bool, **kwargs):
    """``tracked_run(**kwargs)`` when ``track``, else a context yielding a ``NoRun``."""
    if not track:
        prov = run_provenance(kwargs["chapter"], kwargs.get("params") or {}, kwargs.get("inputs"))
        return contextlib.nullcontext(NoRun(prov))
    return tracked_run(**kwargs)
