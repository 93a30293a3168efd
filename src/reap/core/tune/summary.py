"""What a finished (or resumed) study says: its best parameters, a summary for the record
and the plot of its history."""

from __future__ import annotations

from pathlib import Path

import optuna
from optuna.trial import TrialState

from reap.core.io import atomic_write
from reap.core.tune.space import decode_params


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
