"""A resumable, reproducible Optuna study.

* Storage: an RDB URL (default a SQLite file under results/), so a shared database can
  serve several machines and a rerun continues the stored study instead of starting anew.
* Name: chapter, variant and a hash of (search space, objective, and what the trials
  train: the spec and the content of the data files): changing any of them starts a new
  study (and Snakemake reruns tuning and everything downstream), so a rerun on new data
  or with a new spec never resumes trials that were scored on the old ones.
* Reproducibility: the trial that follows k finished trials is sampled by a TPE sampler
  seeded with (seed, k), so the sequence of proposals is a function of the seed and the
  stored history alone — the same whether the study ran in one go or was killed and
  resumed.
* Heartbeats: every running trial beats every HEARTBEAT_INTERVAL seconds in the storage.
  A trial whose heartbeat stopped for GRACE_PERIOD (its process was killed, its machine
  lost) is marked FAIL and tried again with the same parameters (Optuna's
  RetryHeartbeatStaleTrialCallback); a live trial, here or on another machine sharing the
  storage, is never touched.
"""

from __future__ import annotations

import hashlib
import json
import logging
import time
from collections.abc import Callable
from pathlib import Path

import optuna
from optuna.trial import TrialState

from reap.core.io import atomic_write
from reap.core.tune.space import decode_params, suggest

log = logging.getLogger(__name__)
DONE = (TrialState.COMPLETE, TrialState.PRUNED)
HEARTBEAT_INTERVAL = 10  # s between a running trial's heartbeats
GRACE_PERIOD = 30  # s without a heartbeat after which a running trial is taken for dead


def default_storage(results_dir: str | Path = "results") -> str:
    return f"sqlite:///{Path(results_dir).resolve() / 'optuna.db'}"


def open_storage(url: str) -> optuna.storages.BaseStorage:
    """An RDB storage; SQLite files wait for each other instead of failing when locked.

    Several tune jobs of one workflow share one SQLite file; SQLite serialises their
    writes, and a generous busy timeout makes a waiting writer wait, not raise.
    """
    heartbeat = {
        "heartbeat_interval": HEARTBEAT_INTERVAL,
        "grace_period": GRACE_PERIOD,
        "heartbeat_stale_trial_callback": optuna.storages.RetryHeartbeatStaleTrialCallback(max_retry=3),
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


def _trial_sampler(seed: int, trials_done: int, n_startup_trials: int) -> optuna.samplers.TPESampler:
    return optuna.samplers.TPESampler(
        seed=(int(seed) * 1_000_003 + trials_done) % (2**31), n_startup_trials=n_startup_trials, multivariate=True
    )


def _settle_running_trials(study: optuna.Study) -> None:
    """Give trials left RUNNING the grace period to prove they are alive.

    A trial whose process died stops beating; once GRACE_PERIOD has passed it is marked
    FAIL and re-enqueued (see open_storage), so a rerun right after a kill redoes the
    interrupted trial first and proposes the same sequence as a study that never died.
    A trial that keeps beating is another live worker's: it is left alone.
    """
    waited = 0.0
    while waited <= GRACE_PERIOD + HEARTBEAT_INTERVAL:
        optuna.storages.fail_stale_trials(study)
        if not study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
            return
        time.sleep(HEARTBEAT_INTERVAL / 2)
        waited += HEARTBEAT_INTERVAL / 2
    log.info("study %s: trials still running elsewhere are left to their workers", study.study_name)


def _beating(objective: Callable[[optuna.Trial, dict], float], trial: optuna.Trial, space: dict) -> float:
    """Run `objective` once the trial's first heartbeat is stored.

    Optuna records heartbeats from a thread that may not have run yet when the objective
    starts; a process killed in that window leaves a RUNNING trial with no heartbeat,
    which is never taken for stale and blocks the interrupted trial from being redone.
    Recording one beat here, synchronously, closes that window.
    """
    trial.study._storage.record_heartbeat(trial._trial_id)
    return objective(trial, suggest(trial, space))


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
) -> optuna.Study:
    """Run trials until `n_trials` are complete or pruned; return the study.

    `objective(trial, params)` gets the trial (for report/should_prune) and the sampled
    parameters as {dotted key: value}.
    """
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(
        study_name=name,
        storage=open_storage(storage),
        direction=direction,
        pruner=make_pruner(pruner),
        load_if_exists=True,
    )
    _settle_running_trials(study)
    while True:
        done = len(study.get_trials(deepcopy=False, states=DONE))
        if done >= n_trials:
            break
        study.sampler = _trial_sampler(seed, done, n_startup_trials)
        study.optimize(lambda trial: _beating(objective, trial, space), n_trials=1, catch=(), gc_after_trial=True)
        log.info("study %s: %d/%d trials done", name, done + 1, n_trials)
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
