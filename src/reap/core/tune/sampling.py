"""Which trials a study runs: proposals in generations and pruning against finished ones.

Reproducibility: trials come in generations of `batch` (1 unless tune.batch says
otherwise). Generation g is sampled by a TPE sampler seeded with (seed, g) from the
finished trials of generations < g alone, so the sequence of proposals is a function of
the seed and the stored history — the same whether the study ran in one go or was
killed and resumed, and whether one worker ran it or several at once.  The pruner, too,
judges a trial against the earlier generations only.
"""

from __future__ import annotations

import optuna
from optuna.trial import TrialState

from reap.core.tune.space import suggest

DONE = (TrialState.COMPLETE, TrialState.PRUNED)
GENERATION, SLOT = "generation", "slot"  # user attributes of every proposed trial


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


def propose_generation(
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
