"""A resumable, reproducible Optuna study.

* Storage: an RDB URL (default a SQLite file under results/), so a shared database can
  serve several machines and a rerun continues the stored study instead of starting anew.
* Name: chapter, variant and a hash of (search space, objective, and what the trials
  train: the spec and the content of the data files): changing any of them starts a new
  study (and Snakemake reruns tuning and everything downstream), so a rerun on new data
  or with a new spec never resumes trials that were scored on the old ones.
* Reproducibility: trials come in generations of `batch` (1 unless tune.batch says
  otherwise). Generation g is sampled by a TPE sampler seeded with (seed, g) from the
  finished trials of generations < g alone, so the sequence of proposals is a function of
  the seed and the stored history — the same whether the study ran in one go or was
  killed and resumed, and whether one worker ran it or several at once.
* Workers: any number of processes, on any machines sharing the storage, may run one
  study; they share out each generation's trials (see run_study).
* Claims: a worker claims a proposed trial by turning it from WAITING to RUNNING, which
  only one worker may do. PostgreSQL locks the trial's row for it; SQLite ignores row
  locks, so there the claim is taken under the same flock as proposing (storage_lock).
* Heartbeats: every running trial beats every `heartbeat` seconds in the storage. A trial
  whose heartbeat stopped for `grace` seconds (its process was killed, its machine lost)
  is marked FAIL and queued again with the same parameters, generation and slot (rerun,
  at most MAX_DEATHS times); a live trial, here or on another machine sharing the
  storage, is never touched. The three timings (see Timings) are settings: environment
  variables, so that every tune job and worker of a run, on any node, reads the same.
* Interruptions: a trial stopped by KeyboardInterrupt (Ctrl-C, or SIGTERM from Snakemake
  or a SLURM time limit or preemption, which the reap CLI turns into one) is queued again
  at once, with the same parameters, then marked FAIL; the resumed study runs it first and
  so equals one never interrupted.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import time
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import optuna
from optuna.storages._heartbeat import get_heartbeat_thread
from optuna.trial import FrozenTrial, TrialState

from reap.core.io import atomic_write
from reap.core.tracking.dblock import file_lock
from reap.core.tune.space import decode_params, suggest

log = logging.getLogger(__name__)
DONE = (TrialState.COMPLETE, TrialState.PRUNED)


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


GENERATION, SLOT = "generation", "slot"  # user attributes of every proposed trial
MAX_DEATHS = 3  # reruns of a trial whose process died (an interrupted trial is always rerun)
# System attributes of a rerun: those of Optuna's RetryHeartbeatStaleTrialCallback (the
# first trial of the chain, every trial before it) and how many of those died.
FAILED_TRIAL, RETRY_HISTORY, DIED = "failed_trial", "retry_history", "died"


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


def study_name(chapter: str, variant: str, space: dict, objective: str, identity: dict | None = None) -> str:
    """``identity`` (spec, data digests) joins the hash when given."""
    key = {"space": space, "objective": objective, **({"identity": identity} if identity else {})}
    digest = hashlib.sha256(json.dumps(key, sort_keys=True, default=str).encode()).hexdigest()
    return f"{chapter}-{variant}-{digest[:10]}"


def make_pruner(name: str) -> optuna.pruners.BasePruner:
    if name == "median":
        return optuna.pruners.MedianPruner(n_startup_trials=2, n_warmup_steps=1)
    if name == "hyperband":
        return optuna.pruners.HyperbandPruner()
    if name == "none":
        return optuna.pruners.NopPruner()
    raise ValueError(f"unknown pruner {name!r} (median, hyperband or none)")


def _generation_sampler(seed: int, generation: int, n_startup_trials: int) -> optuna.samplers.TPESampler:
    return optuna.samplers.TPESampler(
        seed=(int(seed) * 1_000_003 + generation) % (2**31), n_startup_trials=n_startup_trials, multivariate=True
    )


def generation_of(trial) -> int:
    """The generation a trial was proposed in (-1: not by run_study)."""
    return int(trial.user_attrs.get(GENERATION, -1))


class _EarlierGenerations:
    """A study seen as the trials of the generations before ``generation`` only.

    The pruner decides on it, so whether a trial is pruned depends on finished
    generations, never on how far a sibling of its own generation, running on another
    worker, has got.
    """

    def __init__(self, study: optuna.Study, generation: int):
        self._study, self._generation = study, generation

    def __getattr__(self, name):
        return getattr(self._study, name)

    def get_trials(self, deepcopy: bool = True, states=None):
        trials = self._study.get_trials(deepcopy=deepcopy, states=states)
        return [t for t in trials if generation_of(t) < self._generation]


class GenerationPruner(optuna.pruners.BasePruner):
    """``base`` (a median or no pruner) judging each trial against earlier generations."""

    def __init__(self, base: optuna.pruners.BasePruner):
        self.base = base

    def prune(self, study: optuna.Study, trial) -> bool:
        return self.base.prune(_EarlierGenerations(study, generation_of(trial)), trial)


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


def _propose_generation(
    study: optuna.Study, space: dict, *, seed: int, generation: int, size: int, n_startup_trials: int
) -> None:
    """Enqueue the ``size`` trials of ``generation``, sampled by TPE from the finished
    trials of the earlier generations alone (an in-memory copy of them), with a sampler
    seeded by (seed, generation): the proposals are a function of the seed and the
    finished history, whichever worker proposes them and whenever."""
    history = optuna.create_study(
        direction=study.direction, sampler=_generation_sampler(seed, generation, n_startup_trials)
    )
    for trial in study.get_trials(deepcopy=False, states=DONE):
        history.add_trial(trial)
    for slot in range(size):
        proposal = history.ask()
        suggest(proposal, space)  # left RUNNING in the copy: the next ask draws anew
        study.enqueue_trial(proposal.params, user_attrs={GENERATION: generation, SLOT: slot})


def _claim_waiting_trial(study: optuna.Study, storage: str) -> optuna.Trial | None:
    """A proposed (or queued again) trial, now RUNNING for this worker; None if none is
    left. claim_lock makes the claim exclusive among workers.

    The trial's first heartbeat is stored before it is claimed: Optuna's heartbeat thread
    may not have run yet, and a process killed right after claiming would otherwise leave
    a RUNNING trial with no heartbeat, never taken for stale, blocking its generation for
    good. (A beat on a trial another worker claimed first only refreshes a fresh one.)
    """
    with claim_lock(storage, study.study_name):
        for trial in study.get_trials(deepcopy=False, states=(TrialState.WAITING,)):
            try:
                study._storage.record_heartbeat(trial._trial_id)
                if study._storage.set_trial_state_values(trial._trial_id, TrialState.RUNNING):
                    return optuna.Trial(study, trial._trial_id)
            except optuna.exceptions.UpdateFinishedTrialError:
                continue
    return None


def _run_claimed(study: optuna.Study, trial: optuna.Trial, objective, space: dict) -> None:
    """Run one claimed trial with heartbeats and tell the study how it ended.

    Interrupted (KeyboardInterrupt: Ctrl-C, or SIGTERM as the reap CLI raises it), the
    trial is queued again with its parameters before it is marked FAIL, so that at no
    moment does its generation look finished to another worker; the resumed study runs it
    again instead of proposing from a history that lacks it. A second signal or a kill in
    between leaves it RUNNING, to be rerun once it goes stale (rerun queues it once).
    """
    storage = study._storage
    try:
        with get_heartbeat_thread(trial._trial_id, storage):
            value = objective(trial, suggest(trial, space))
    except optuna.TrialPruned:
        study.tell(trial, state=TrialState.PRUNED)
        return
    except KeyboardInterrupt:
        running = storage.get_trial(trial._trial_id)
        if running.state == TrialState.RUNNING:
            rerun(study, running, died=False)
            study.tell(trial, state=TrialState.FAIL)
            log.warning("study %s: trial %d interrupted, queued again", study.study_name, trial.number)
        raise
    except BaseException:
        study.tell(trial, state=TrialState.FAIL)
        raise
    study.tell(trial, value)


def run_study(
    *,
    name: str,
    storage: str,
    space: dict,
    n_trials: int,
    seed: int,
    direction: str,
    pruner: str,
    objective: Callable[[optuna.Trial, dict], float],
    n_startup_trials: int = 3,
    batch: int = 1,
) -> optuna.Study:
    """Run trials until `n_trials` are complete or pruned; return the study.

    `objective(trial, params)` gets the trial (for report/should_prune) and the sampled
    parameters as {dotted key: value}.

    Trials come in generations of ``batch`` (see _propose_generation). Any number of
    workers may run this on one storage at once: each claims proposed trials until none
    is left, waits while other workers' trials of the generation run, and the first to
    find a generation finished proposes the next (under storage_lock). Proposals and
    pruning read finished generations only, so the trials, and the best of them, are the
    same whether one worker ran the study or several (the objective being deterministic);
    with batch 1 it is the sequential study.
    """
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    timings = Timings.from_env()
    with claim_lock(storage, name):  # workers starting at once on a new SQLite file would all create its tables
        study = optuna.create_study(
            study_name=name,
            storage=open_storage(storage, timings),
            direction=direction,
            pruner=GenerationPruner(make_pruner(pruner)),
            load_if_exists=True,
        )
    while True:
        trial = _claim_waiting_trial(study, storage)
        if trial is not None:
            _run_claimed(study, trial, objective, space)
            log.info("study %s: trial %d done", name, trial.number)
            continue
        if study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
            # Another worker's trial, or a dead one's: failed and re-enqueued with the same
            # parameters once its heartbeat is `grace` old. Wait for the generation.
            with claim_lock(storage, name):
                optuna.storages.fail_stale_trials(study)
            time.sleep(timings.poll)
            continue
        with storage_lock(storage, name):
            if study.get_trials(deepcopy=False, states=(TrialState.WAITING, TrialState.RUNNING)):
                continue  # another worker proposed meanwhile
            done = len(study.get_trials(deepcopy=False, states=DONE))
            if done >= n_trials:
                break
            generation = 1 + max((generation_of(t) for t in study.get_trials(deepcopy=False)), default=-1)
            _propose_generation(
                study,
                space,
                seed=seed,
                generation=generation,
                size=min(int(batch), n_trials - done),
                n_startup_trials=n_startup_trials,
            )
    return study


def best_params(study: optuna.Study) -> dict:
    return decode_params(study.best_trial.params)


def summary(study: optuna.Study) -> dict:
    """Best value and parameters, per-parameter importance, and the history of trials."""
    completed = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    importances: dict = {}
    if len(completed) >= 2 and completed[0].params:
        try:
            importances = {k: float(v) for k, v in optuna.importance.get_param_importances(study).items()}
        except (RuntimeError, ValueError) as error:  # e.g. every trial proposed the same values
            importances = {"unavailable": str(error)}
    return {
        "study": study.study_name,
        "direction": study.direction.name.lower(),
        "best_value": study.best_value,
        "best_params": best_params(study),
        "best_trial": study.best_trial.number,
        "importances": importances,
        "trials": [
            {"number": t.number, "state": t.state.name, "value": t.value, "params": decode_params(t.params)}
            for t in study.get_trials(deepcopy=False)
        ],
    }


def plot_history(study: optuna.Study, out_png: str | Path, title: str) -> None:
    """Optimisation history (objective per trial and best so far), PNG and PDF."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    trials = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    numbers = [t.number for t in trials]
    values = [t.value for t in trials]
    best = []
    for value in values:
        if not best:
            best.append(value)
        else:
            best.append(min(best[-1], value) if study.direction.name == "MINIMIZE" else max(best[-1], value))
    pruned = study.get_trials(deepcopy=False, states=(TrialState.PRUNED,))
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(numbers, values, "o", color="tab:blue", label="completed trial")
    ax.step(numbers, best, where="post", color="tab:red", label="best so far")
    if pruned:
        ax.plot([t.number for t in pruned], [min(values or [0])] * len(pruned), "x", color="gray", label="pruned")
    ax.set_xlabel("trial")
    ax.set_ylabel("objective")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    out_png = Path(out_png)
    atomic_write(out_png, lambda tmp: fig.savefig(tmp, format="png", dpi=120))
    atomic_write(out_png.with_suffix(".pdf"), lambda tmp: fig.savefig(tmp, format="pdf"))
    plt.close(fig)
