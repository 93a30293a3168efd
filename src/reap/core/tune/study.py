"""A resumable, reproducible Optuna study, run by any number of workers.

* Name: chapter, variant and a hash of (search space, objective, and what the trials
  train: the spec and the content of the data files): changing any of them starts a new
  study (and Snakemake reruns tuning and everything downstream), so a rerun on new data
  or with a new spec never resumes trials that were scored on the old ones.
* Workers: any number of processes, on any machines sharing the storage, may run one
  study; they share out each generation's trials (see run_study). The storage, the locks
  that make claims exclusive and the heartbeats that find a dead worker's trial are
  ``reap.core.tune.storage``; how generations are proposed and pruned,
  ``reap.core.tune.sampling``; the summary and plot of a study, ``reap.core.tune.summary``.
* Interruptions: a trial stopped by KeyboardInterrupt (Ctrl-C, or SIGTERM from Snakemake
  or a SLURM time limit or preemption, which the reap CLI turns into one) is queued again
  at once, with the same parameters, then marked FAIL; the resumed study runs it first and
  so equals one never interrupted.
"""

from __future__ import annotations

import hashlib
import json
import logging
import time
from collections.abc import Callable

import optuna
from optuna.storages._heartbeat import get_heartbeat_thread
from optuna.trial import TrialState

from reap.core.tune.sampling import DONE, GenerationPruner, generation_of, make_pruner, propose_generation
from reap.core.tune.space import suggest
from reap.core.tune.storage import Timings, claim_lock, open_storage, rerun, storage_lock

log = logging.getLogger(__name__)


def study_name(chapter: str, variant: str, space: dict, objective: str, identity: dict | None = None) -> str:
    """``identity`` (spec, data digests) joins the hash when given."""
    key = {"space": space, "objective": objective, **({"identity": identity} if identity else {})}
    digest = hashlib.sha256(json.dumps(key, sort_keys=True, default=str).encode()).hexdigest()
    return f"{chapter}-{variant}-{digest[:10]}"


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

    Trials come in generations of ``batch`` (see ``sampling.propose_generation``). Any number of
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
            propose_generation(
                study,
                space,
                seed=seed,
                generation=generation,
                size=min(int(batch), n_trials - done),
                n_startup_trials=n_startup_trials,
            )
    return study
