"""One Optuna study on PostgreSQL, run by two worker processes at once as by two nodes:
the workers share out each generation's trials, and the trials and the best parameters
are those a single worker finds."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import optuna

from reap.core.tune.storage import Timings

from conftest import REPO

SPACE = {
    "lr": {"type": "float", "low": 1e-4, "high": 1e-2, "log": True},
    "latent_dim": {"type": "int", "low": 8, "high": 64, "step": 8},
}

WORKER = textwrap.dedent("""
    import os, sys, time
    from pathlib import Path
    sys.path.insert(0, {src!r})
    from reap.core.tune.study import run_study

    def objective(trial, params):
        trial.set_user_attr("worker", os.getpid())
        value = (params["train.lr"] - 3e-3) ** 2 * 1e4 + abs(params["train.latent_dim"] - 32) / 32
        for step in range(3):
            trial.report(value + 1.0 / (step + 1), step)
            time.sleep(0.2)  # long enough that the other worker claims the generation's other trial
        return value

    # Start together, as jobs that SLURM placed at once: every worker is up before any claims.
    ready = Path({ready!r})
    (ready / str(os.getpid())).touch()
    deadline = time.monotonic() + 120
    while len(list(ready.iterdir())) < {n} and time.monotonic() < deadline:
        time.sleep(0.05)
    run_study(name={name!r}, storage={storage!r}, space={space!r}, n_trials=8, batch=2, seed=5,
              direction="minimize", pruner="median", objective=objective)
""")


def _workers(name: str, storage: str, n: int, ready: Path) -> None:
    ready.mkdir()
    script = WORKER.format(src=str(REPO / "src"), name=name, storage=storage, space=SPACE, ready=str(ready), n=n)
    env = {**os.environ, Timings.ENV["poll"]: "1"}  # a waiting worker looks again each second, not each 2 s
    procs = [
        subprocess.Popen([sys.executable, "-c", script], stderr=subprocess.PIPE, text=True, env=env) for _ in range(n)
    ]
    for proc in procs:
        _, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err[-3000:]


def _trials(name: str, storage: str):
    study = optuna.load_study(study_name=name, storage=storage)
    rows = {
        (t.user_attrs["generation"], t.user_attrs["slot"]): (t.state.name, t.params, t.value)
        for t in study.get_trials(deepcopy=False)
    }
    return study, rows


def test_two_workers_share_a_study_and_find_what_one_worker_finds(postgres, tmp_path):
    _workers("one-worker", postgres, 1, tmp_path / "one")
    _workers("two-workers", postgres, 2, tmp_path / "two")
    alone, trials_alone = _trials("one-worker", postgres)
    shared, trials_shared = _trials("two-workers", postgres)
    assert len(trials_shared) == len(shared.trials) == 8  # every slot run once, none twice
    assert trials_shared == trials_alone
    assert shared.best_params == alone.best_params and shared.best_value == alone.best_value
    assert len({t.user_attrs["worker"] for t in shared.trials}) == 2  # both workers ran trials
