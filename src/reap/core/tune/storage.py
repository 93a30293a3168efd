"""Where a study lives and who may change it when: the storage, the locks of its workers and
the recovery of a trial that did not finish.

* Storage: an RDB URL (default a SQLite file under results/), so a shared database can
  serve several machines and a rerun continues the stored study instead of starting anew.
* Claims: a worker claims a proposed trial by turning it from WAITING to RUNNING, which
  only one worker may do. PostgreSQL locks the trial's row for it; SQLite ignores row
  locks, so there the claim is taken under the same flock as proposing (storage_lock).
* Heartbeats: every running trial beats every `heartbeat` seconds in the storage. A trial
  whose heartbeat stopped for `grace` seconds (its process was killed, its machine lost)
  is marked FAIL and queued again with the same parameters, generation and slot (rerun,
  at most MAX_DEATHS times); a live trial, here or on another machine sharing the
  storage, is never touched. The three timings (see Timings) are settings: environment
  variables, so that every tune job and worker of a run, on any node, reads the same.
"""

from __future__ import annotations

import contextlib
import logging
import os
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import optuna
from optuna.trial import FrozenTrial, TrialState

from reap.core.tracking.dblock import file_lock

log = logging.getLogger(__name__)

MAX_DEATHS = 3  # reruns of a trial whose process died (an interrupted trial is always rerun)
# System attributes of a rerun: those of Optuna's RetryHeartbeatStaleTrialCallback (the
# first trial of the chain, every trial before it) and how many of those died.
FAILED_TRIAL, RETRY_HISTORY, DIED = "failed_trial", "retry_history", "died"


@dataclass(frozen=True)
class Timings:
    """How often a running trial beats, how long a silent one lives, how often a waiting
    worker looks again (whole seconds: Optuna's storage takes integers).

    The defaults suit a cluster: a beat every 10 s costs one row update, and 30 s of
    silence outlasts a busy database or a paused node. Each can be set by its variable in
    the environment of every tune job (a SLURM profile's ``envvars``, or the shell); the
    tests shorten them instead of waiting out the cluster's.
    """

    heartbeat: int = 10  # REAP_TUNE_HEARTBEAT_S: s between a running trial's heartbeats
    grace: int = 30  # REAP_TUNE_GRACE_S: s without a heartbeat after which a trial is taken for dead
    poll: int = 2  # REAP_TUNE_POLL_S: s between looks at a generation other workers are finishing

    ENV = {"heartbeat": "REAP_TUNE_HEARTBEAT_S", "grace": "REAP_TUNE_GRACE_S", "poll": "REAP_TUNE_POLL_S"}

    @classmethod
    def from_env(cls, environ=os.environ) -> Timings:
        values = {}
        for field, var in cls.ENV.items():
            if var not in environ:
                continue
            try:
                values[field] = int(environ[var])
            except ValueError:
                raise ValueError(f"{var}={environ[var]!r}: a whole number of seconds") from None
            if values[field] < 1:
                raise ValueError(f"{var}={environ[var]!r}: at least 1 s")
        timings = cls(**values)
        if timings.grace <= timings.heartbeat:
            raise ValueError(
                f"{cls.ENV['grace']} ({timings.grace} s) must exceed {cls.ENV['heartbeat']} ({timings.heartbeat} s):"
                " a live trial would be taken for dead between two beats"
            )
        return timings


def default_storage(results_dir: str | Path = "results") -> str:
    return f"sqlite:///{Path(results_dir).resolve() / 'optuna.db'}"


def open_storage(url: str, timings: Timings | None = None) -> optuna.storages.BaseStorage:
    """An RDB storage; SQLite files wait for each other instead of failing when locked.

    Several tune jobs of one workflow share one SQLite file; SQLite serialises their
    writes, and a generous busy timeout makes a waiting writer wait, not raise.
    """
    timings = timings or Timings.from_env()
    heartbeat = {
        "heartbeat_interval": timings.heartbeat,
        "grace_period": timings.grace,
        "heartbeat_stale_trial_callback": rerun,
    }
    if url.startswith("sqlite:///"):
        Path(url[len("sqlite:///") :]).parent.mkdir(parents=True, exist_ok=True)
        return optuna.storages.RDBStorage(url, engine_kwargs={"connect_args": {"timeout": 300}}, **heartbeat)
    return optuna.storages.RDBStorage(url, **heartbeat)


def rerun(study: optuna.Study, trial: FrozenTrial, *, died: bool = True) -> None:
    """Queue ``trial``, which did not finish, again: a WAITING trial with its parameters,
    user attributes (generation, slot) and system attributes (the proposal's fixed
    parameters), which the next free worker claims first.

    The storage's stale-trial callback (``died``: its process was lost) and what an
    interrupted trial gets (``died=False``). A trial is queued again once however often
    this is called for it, so a trial that was interrupted and then went stale as well is
    not run twice. A trial whose process died MAX_DEATHS times (it kills its worker: out
    of memory, say) is given up; interruptions, not the trial's doing, do not count.
    """
    if any(trial.number in t.system_attrs.get(RETRY_HISTORY, ()) for t in study.get_trials(deepcopy=False)):
        return
    deaths = int(trial.system_attrs.get(DIED, 0)) + int(died)
    if deaths > MAX_DEATHS:
        log.warning("study %s: trial %d died %d times; not run again", study.study_name, trial.number, deaths)
        return
    study.add_trial(
        optuna.create_trial(
            state=TrialState.WAITING,
            params=trial.params,
            distributions=trial.distributions,
            user_attrs=trial.user_attrs,
            system_attrs={
                **trial.system_attrs,
                FAILED_TRIAL: trial.system_attrs.get(FAILED_TRIAL, trial.number),
                RETRY_HISTORY: [*trial.system_attrs.get(RETRY_HISTORY, ()), trial.number],
                DIED: deaths,
            },
        )
    )


@contextlib.contextmanager
def storage_lock(storage: str, key: str) -> Iterator[None]:
    """One proposer at a time per study: an flock beside a SQLite file, a PostgreSQL
    advisory lock on a shared server (held by its own connection, freed if the holder
    dies). On SQLite the flock also makes claims and stale-trial checks exclusive
    (claim_lock)."""
    if storage.startswith("sqlite:///"):
        with file_lock(storage[len("sqlite:///") :] + ".propose.lock"):
            yield
        return
    if storage.startswith(("postgresql", "postgres")):
        import sqlalchemy

        engine = sqlalchemy.create_engine(storage, poolclass=sqlalchemy.pool.NullPool)
        lock_id = zlib.crc32(key.encode()) & 0x7FFFFFFF
        try:
            with engine.connect() as connection:
                connection.execute(sqlalchemy.text("SELECT pg_advisory_lock(:k)"), {"k": lock_id})
                unlock = sqlalchemy.text("SELECT pg_advisory_unlock(:k)")
                try:
                    yield
                except BaseException:
                    try:  # a failed unlock must not hide why the block failed (closing frees the lock anyway)
                        connection.execute(unlock, {"k": lock_id})
                    except Exception:
                        log.exception("study %s: releasing the proposal lock failed; the error under it follows", key)
                    raise
                connection.execute(unlock, {"k": lock_id})
        finally:
            engine.dispose()
        return
    raise ValueError(f"tune storage {storage.split(':', 1)[0]!r}: only sqlite and postgresql can be shared by workers")


def claim_lock(storage: str, key: str) -> contextlib.AbstractContextManager:
    """What makes a change of a trial's state from what a worker just read exclusive.

    Optuna's RDB storage reads the trial ``SELECT ... FOR UPDATE`` before changing its
    state: on PostgreSQL a second worker waits for the row and then sees the first one's
    change. SQLite ignores the clause and two workers both read WAITING (or both RUNNING,
    when failing a stale trial) and both change it, so there it is the proposers' flock.
    """
    return storage_lock(storage, key) if storage.startswith("sqlite:///") else contextlib.nullcontext()
