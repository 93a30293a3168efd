"""The tune stage: reproducible proposals, resumable studies, tuned parameters applied."""

import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time

import optuna
import pytest

from reap.core.tune.space import apply_params, suggest
from reap.core.tune.storage import Timings
from reap.core.tune.study import run_study, study_name

# The cluster's heartbeat timings (10 s beats, 30 s grace) shortened, so that the tests of
# dead and live workers wait seconds, not minutes. Subprocesses inherit them.
FAST = Timings(heartbeat=1, grace=4, poll=1)


@pytest.fixture(autouse=True)
def fast_heartbeats(monkeypatch):
    for field, var in Timings.ENV.items():
        monkeypatch.setenv(var, str(getattr(FAST, field)))


SPACE = {
    "lr": {"type": "float", "low": 1e-4, "high": 1e-2, "log": True},
    "latent_dim": {"type": "int", "low": 8, "high": 64, "step": 8},
    "hidden": {"type": "categorical", "choices": [[64, 64], [128, 128]]},
}


def _quadratic(trial, params):
    """A cheap objective with intermediate values, so pruning has something to read."""
    value = (params["train.lr"] - 3e-3) ** 2 * 1e4 + abs(params["train.latent_dim"] - 32) / 32
    for step in range(3):
        trial.report(value + 1.0 / (step + 1), step)
    return value


def _completed_params(study):
    return [t.params for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]


def test_same_seed_same_space_gives_the_same_proposals(tmp_path):
    runs = []
    for name in ("a", "b"):
        study = run_study(
            name="s",
            storage=f"sqlite:///{tmp_path / name}.db",
            space=SPACE,
            n_trials=6,
            seed=3,
            direction="minimize",
            pruner="none",
            objective=_quadratic,
        )
        runs.append(_completed_params(study))
    assert runs[0] == runs[1]
    other = run_study(
        name="s",
        storage=f"sqlite:///{tmp_path / 'c'}.db",
        space=SPACE,
        n_trials=6,
        seed=4,
        direction="minimize",
        pruner="none",
        objective=_quadratic,
    )
    assert _completed_params(other) != runs[0]


def test_rerun_continues_the_stored_study(tmp_path):
    storage = f"sqlite:///{tmp_path / 'optuna.db'}"
    first = run_study(
        name="s",
        storage=storage,
        space=SPACE,
        n_trials=3,
        seed=1,
        direction="minimize",
        pruner="none",
        objective=_quadratic,
    )
    stored = _completed_params(first)
    second = run_study(
        name="s",
        storage=storage,
        space=SPACE,
        n_trials=5,
        seed=1,
        direction="minimize",
        pruner="none",
        objective=_quadratic,
    )
    assert len(second.trials) == 5  # two more, not five new
    assert _completed_params(second)[:3] == stored


KILLER = textwrap.dedent("""
    import os, sys
    sys.path.insert(0, {src!r})
    from reap.core.tune.study import run_study
    SPACE = {space!r}
    def objective(trial, params):
        if trial.number == {kill_at}:
            os._exit(9)  # the process dies mid-trial, as under SIGKILL
        return params["train.lr"] * 1000 + params["train.latent_dim"]
    run_study(name="s", storage={storage!r}, space=SPACE, n_trials=5, seed=11, direction="minimize",
              pruner="none", objective=objective)
""")


def test_killed_study_resumes_from_stored_trials_with_the_same_proposals(tmp_path):
    src = os.path.join(os.path.dirname(__file__), "..", "..", "src")
    storage = f"sqlite:///{tmp_path / 'killed.db'}"
    script = KILLER.format(src=os.path.abspath(src), space=SPACE, kill_at=2, storage=storage)
    died = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert died.returncode == 9
    partial = optuna.load_study(study_name="s", storage=storage)
    assert [t.state.name for t in partial.trials] == ["COMPLETE", "COMPLETE", "RUNNING"]
    # The dead trial beat at least once before its objective ran, or it would never be taken for stale.
    with sqlite3.connect(tmp_path / "killed.db") as db:
        beats = db.execute("SELECT COUNT(*) FROM trial_heartbeats WHERE trial_id = ?", (partial.trials[2]._trial_id,))
        assert beats.fetchone()[0] == 1
    resumed = subprocess.run([sys.executable, "-c", script.replace("== 2", "== -1")], capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    study = optuna.load_study(study_name="s", storage=storage)
    assert sum(t.state.name == "COMPLETE" for t in study.trials) == 5
    assert study.trials[2].state.name == "FAIL"
    # The interrupted trial is redone first, and the whole sequence matches a study that never died.
    uninterrupted = subprocess.run(
        [
            sys.executable,
            "-c",
            script.replace(repr(storage), repr(f"sqlite:///{tmp_path / 'u.db'}")).replace("== 2", "== -1"),
        ],
        capture_output=True,
        text=True,
    )
    assert uninterrupted.returncode == 0, uninterrupted.stderr
    clean = optuna.load_study(study_name="s", storage=f"sqlite:///{tmp_path / 'u.db'}")
    assert _completed_params(study) == _completed_params(clean)


def test_median_pruner_prunes_a_clearly_worse_trial(tmp_path):
    def objective(trial, params):
        bad = trial.number >= 3
        for step in range(5):
            trial.report(10.0 if bad else 1.0 / (step + 1), step)
            if trial.should_prune():
                raise optuna.TrialPruned()
        return 10.0 if bad else 0.2

    study = run_study(
        name="p",
        storage=f"sqlite:///{tmp_path / 'p.db'}",
        space=SPACE,
        n_trials=4,
        seed=0,
        direction="minimize",
        pruner="median",
        objective=objective,
    )
    assert study.trials[3].state.name == "PRUNED"


def test_study_name_changes_with_the_search_space():
    assert study_name("ch4", "v", SPACE, "val_loss") == study_name("ch4", "v", dict(SPACE), "val_loss")
    narrower = {**SPACE, "lr": {"type": "float", "low": 1e-4, "high": 1e-3, "log": True}}
    assert study_name("ch4", "v", narrower, "val_loss") != study_name("ch4", "v", SPACE, "val_loss")
    assert study_name("ch4", "v", SPACE, "rollout") != study_name("ch4", "v", SPACE, "val_loss")


def test_params_land_in_the_training_spec():
    spec = {"observation": "gray", "train": {"lr": 1e-3, "epochs": {"joint": 2}}}
    out = apply_params(spec, {"train.lr": 5e-4, "train.hidden": [64, 64], "head.n_bins": 16})
    assert out["train"] == {"lr": 5e-4, "hidden": [64, 64], "epochs": {"joint": 2}}
    assert out["head"] == {"n_bins": 16}
    assert spec["train"]["lr"] == 1e-3  # the original is untouched


def test_list_choices_round_trip_through_the_storage(tmp_path):
    study = optuna.create_study(storage=f"sqlite:///{tmp_path / 'c.db'}")
    trial = study.ask()
    params = suggest(trial, {"hidden": SPACE["hidden"]})
    assert params["train.hidden"] in ([64, 64], [128, 128])


def test_unknown_distribution_type_is_named():
    study = optuna.create_study()
    with pytest.raises(ValueError, match="lr: unknown type 'uniform'"):
        suggest(study.ask(), {"lr": {"type": "uniform", "low": 0, "high": 1}})


def test_study_name_changes_with_what_the_trials_train_on(tmp_path):
    from reap.core.io import file_digest

    a, b = tmp_path / "a.hdf5", tmp_path / "b.hdf5"
    a.write_bytes(b"demonstrations")
    b.write_bytes(b"other demonstrations")
    same = {"spec": {"train": {"epochs": 3}}, "data": [file_digest(a)]}
    name = study_name("ch5", "v", SPACE, "val_loss", same)
    assert name == study_name(
        "ch5", "v", SPACE, "val_loss", {"spec": {"train": {"epochs": 3}}, "data": [file_digest(a)]}
    )
    assert name != study_name("ch5", "v", SPACE, "val_loss", {**same, "data": [file_digest(b)]})  # new data
    assert name != study_name("ch5", "v", SPACE, "val_loss", {**same, "spec": {"train": {"epochs": 4}}})


LIVE_WORKER = textwrap.dedent("""
    import sys, time
    sys.path.insert(0, {src!r})
    from reap.core.tune.study import run_study
    def objective(trial, params):
        open({ready!r}, "w").close()
        time.sleep({busy})  # twice the grace period, alive and beating all along
        return 1.0
    run_study(name="s", storage={storage!r}, space={space!r}, n_trials=1, seed=3, direction="minimize",
              pruner="none", objective=objective)
""")


def test_a_live_trial_of_another_worker_is_never_failed(tmp_path):
    # Resuming a study used to mark every RUNNING trial failed, another machine's live one
    # included. A second worker now waits for the live trial of the generation to finish.
    src = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", "src"))
    storage, ready = f"sqlite:///{tmp_path / 'shared.db'}", tmp_path / "ready"
    worker = subprocess.Popen(
        [
            sys.executable,
            "-c",
            LIVE_WORKER.format(src=src, ready=str(ready), storage=storage, space=SPACE, busy=2 * FAST.grace),
        ]
    )
    try:
        deadline = time.time() + 60
        while not ready.exists() and time.time() < deadline:
            time.sleep(0.2)
        assert ready.exists()
        study = run_study(
            name="s",
            storage=storage,
            space=SPACE,
            n_trials=1,
            seed=3,
            direction="minimize",
            pruner="none",
            objective=_quadratic,
        )
        assert [(t.state.name, t.value) for t in study.trials] == [("COMPLETE", 1.0)]
        assert worker.wait(timeout=30) == 0
    finally:
        worker.kill()
        worker.wait()


def test_a_changed_spec_seed_or_data_starts_a_new_study(tmp_path, monkeypatch):
    # A study resumed by name alone reran zero trials after an edit and wrote tuned.yaml
    # from trials scored on the old spec; every input of the objective names it now.
    from reap.core.tune.stage import run_variant_study

    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    data = tmp_path / "shard.bin"
    data.write_bytes(b"first")
    calls = []

    def study(spec, seed, tag):
        def make_objective(parent, trial_seed):
            return lambda trial, params: calls.append(tag) or _quadratic(trial, params)

        cfg = {"n_trials": 2, "seed": seed, "pruner": "none", "storage": f"sqlite:///{tmp_path / 'o.db'}"}
        return run_variant_study(
            chapter="chx",
            variant="v",
            spec=spec,
            space=SPACE,
            objective_name="val_loss",
            direction="minimize",
            tune_cfg=cfg,
            out_yaml=str(tmp_path / f"{tag}.yaml"),
            summary_dir=str(tmp_path / tag),
            data_paths=[data],
            make_objective=make_objective,
        )

    names = [study({"train": {"epochs": 1}}, 0, "a")["study"], study({"train": {"epochs": 1}}, 0, "again")["study"]]
    assert names[0] == names[1] and calls.count("again") == 0  # the same inputs resume: no new trials
    names.append(study({"train": {"epochs": 2}}, 0, "spec")["study"])
    names.append(study({"train": {"epochs": 1}}, 1, "seed")["study"])
    data.write_bytes(b"regenerated")
    names.append(study({"train": {"epochs": 1}}, 0, "data")["study"])
    assert len(set(names)) == 4 and all(calls.count(tag) == 2 for tag in ("spec", "seed", "data"))


def test_heartbeat_timings_are_settings_with_checked_values():
    assert Timings.from_env({}) == Timings(heartbeat=10, grace=30, poll=2)  # the cluster's defaults
    assert Timings.from_env({"REAP_TUNE_GRACE_S": "90", "REAP_TUNE_POLL_S": "5"}) == Timings(10, 90, 5)
    with pytest.raises(ValueError, match="REAP_TUNE_HEARTBEAT_S='2.5': a whole number of seconds"):
        Timings.from_env({"REAP_TUNE_HEARTBEAT_S": "2.5"})
    with pytest.raises(ValueError, match="REAP_TUNE_POLL_S='0': at least 1 s"):
        Timings.from_env({"REAP_TUNE_POLL_S": "0"})
    with pytest.raises(ValueError, match=r"REAP_TUNE_GRACE_S \(10 s\) must exceed REAP_TUNE_HEARTBEAT_S \(10 s\)"):
        Timings.from_env({"REAP_TUNE_GRACE_S": "10"})


def _racing_worker(storage, start, ran):
    """One of several tune workers started at once on one SQLite study (forked).

    Its database is slow between reading a WAITING trial's row and writing it RUNNING
    (what a busy disk or CPU does now and then), so that workers claiming at about the same
    time reliably overlap there.
    """
    from optuna.storages._rdb import models

    find = models.TrialModel.find_or_raise_by_id.__func__

    def slow_find(cls, trial_id, session, for_update=False):
        trial = find(cls, trial_id, session, for_update)
        if for_update and trial.state == optuna.trial.TrialState.WAITING:
            time.sleep(0.1)
        return trial

    models.TrialModel.find_or_raise_by_id = classmethod(slow_find)

    def objective(trial, params):
        (ran / f"{trial.number}-{os.getpid()}").touch()  # who ran which trial
        return params["train.lr"] * 1000 + params["train.latent_dim"]

    start.wait(timeout=30)
    run_study(
        name="race",
        storage=storage,
        space=SPACE,
        n_trials=4,
        seed=5,
        direction="minimize",
        pruner="none",
        objective=objective,
        batch=4,
    )


@pytest.mark.parametrize("new_file", [False, True], ids=["stored study", "new file"])
def test_workers_on_one_sqlite_study_never_claim_the_same_trial(tmp_path, new_file):
    # SQLite ignores SELECT ... FOR UPDATE, so workers reading a trial WAITING at once all
    # claimed it: each ran it, and all but the first crashed telling a COMPLETE trial.
    # Started at once on a new file, they also all created its tables and crashed.
    import multiprocessing

    storage, ran, workers = f"sqlite:///{tmp_path / 'race.db'}", tmp_path / "ran", 4
    ran.mkdir()
    if not new_file:
        optuna.create_study(study_name="race", storage=storage, direction="minimize")
    fork = multiprocessing.get_context("fork")
    start = fork.Barrier(workers)
    processes = [fork.Process(target=_racing_worker, args=(storage, start, ran)) for _ in range(workers)]
    for process in processes:
        process.start()
    for process in processes:
        process.join(timeout=60)
    for process in processes:
        if process.is_alive():
            process.kill()
    assert [p.exitcode for p in processes] == [0] * workers
    assert sorted(int(path.name.split("-")[0]) for path in ran.iterdir()) == [0, 1, 2, 3]  # each ran once
    study = optuna.load_study(study_name="race", storage=storage)
    assert [t.state.name for t in study.trials] == ["COMPLETE"] * 4


INTERRUPTED = textwrap.dedent("""
    import pathlib, signal, sys, time
    sys.path.insert(0, {src!r})
    from reap.cli import stop_on_sigterm
    from reap.core.tune.study import run_study
    stop_on_sigterm()  # as every reap job does: SIGTERM unwinds as KeyboardInterrupt
    # Ctrl-C as in a terminal: a child of a background (CI) shell starts with SIGINT ignored
    signal.signal(signal.SIGINT, signal.default_int_handler)
    def objective(trial, params):
        if trial.number == 2:
            pathlib.Path({ready!r}).touch()
            time.sleep(60)  # interrupted here
        return params["train.lr"] * 1000 + params["train.latent_dim"]
    run_study(name="s", storage={storage!r}, space={space!r}, n_trials=5, seed=11, direction="minimize",
              pruner="none", objective=objective)
""")


def _linear(trial, params):
    return params["train.lr"] * 1000 + params["train.latent_dim"]


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_an_interrupted_trial_is_rerun_with_its_parameters(tmp_path, signum):
    # A trial stopped by SIGTERM (Snakemake, a SLURM time limit, preemption) or Ctrl-C was
    # marked failed and never rerun: the resumed study proposed from another history.
    src = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", "src"))
    storage, ready = f"sqlite:///{tmp_path / 'interrupted.db'}", tmp_path / "ready"
    script = INTERRUPTED.format(src=src, ready=str(ready), storage=storage, space=SPACE)
    job = subprocess.Popen([sys.executable, "-c", script], stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 60
        while not ready.exists() and time.time() < deadline and job.poll() is None:
            time.sleep(0.05)
        assert ready.exists()
        job.send_signal(signum)
        _, stderr = job.communicate(timeout=30)
    finally:
        job.kill()
        job.wait()
    assert "KeyboardInterrupt" in stderr  # it unwound, it was not killed
    settings = dict(space=SPACE, n_trials=5, seed=11, direction="minimize", pruner="none", objective=_linear)
    resumed = run_study(name="s", storage=storage, **settings)
    clean = run_study(name="s", storage=f"sqlite:///{tmp_path / 'clean.db'}", **settings)
    assert _completed_params(resumed) == _completed_params(clean)
    assert resumed.best_params == clean.best_params
    # The interrupted trial failed and was queued again at once (no grace period to wait).
    assert [t.state.name for t in resumed.trials] == ["COMPLETE"] * 2 + ["FAIL"] + ["COMPLETE"] * 3
    assert resumed.trials[3].params == resumed.trials[2].params
