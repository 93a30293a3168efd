"""The epochs every chapter trains by: one loop, the chapter supplying only what is its own.

A chapter hands ``fit`` its model, one epoch's batches, a ``step`` that turns a batch into
its loss and the figures to average, and a ``validate`` hook: what lerobot leaves to a
policy's ``forward`` and robomimic to an algorithm's ``train_on_batch``.  The loop owns the
rest, in one order for every chapter, so that an epoch means the same in every table:

    every epoch    model.train(); the chapter's batches, each: step, zero_grad, backward,
                   gradient clipping (when the recipe names a norm), optimiser step, the
                   per-step learning rate; then the per-epoch learning rate
    after it       validation (the chapter's hook: any noise it draws comes from its own
                   or a forked generator, so the training's stream does not depend on it),
                   the epoch's row, the best weights so far (when asked), the row to MLflow,
                   the epoch's line on stderr, and last ``callback(epoch, row)``, which may
                   raise to stop (Optuna pruning)

Nothing here draws a random number: the batch order comes from the chapter's own generator
(``shuffled``), so a chapter's numbers depend on its draws alone.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import torch
from tqdm import tqdm

from reap.core.train.optim import make_lr_schedule, make_optimiser


@dataclass(frozen=True)
class Recipe:
    """How the parameters are optimised: the settings every chapter's spec names in its own words."""

    epochs: int
    lr: float
    weight_decay: float = 0.0
    optimiser: str = "adam"  # adam | adamw (reap.core.train.optim)
    lr_schedule: str = "constant"  # cosine | constant
    schedule_every: str = "step"  # step | epoch: what the cosine counts
    grad_clip: float | None = None  # the gradients' largest total norm; None: not clipped

    @classmethod
    def from_settings(cls, settings: dict, **fixed) -> Recipe:
        """The recipe a spec's ``train`` block names in the words every chapter shares: epochs,
        lr, weight_decay (none when absent), grad_clip (null, 0 or absent: not clipped);
        ``fixed`` is what the chapter does not leave to its settings (optimiser, schedule)."""
        clip = settings.get("grad_clip")
        return cls(
            epochs=int(settings["epochs"]),
            lr=float(settings["lr"]),
            weight_decay=float(settings.get("weight_decay", 0.0)),
            grad_clip=float(clip) if clip else None,
            **fixed,
        )


@dataclass
class Fit:
    """What a training left behind: one row per epoch, its throughput, the best epoch's weights."""

    epochs: list[dict] = field(default_factory=list)
    steps: int = 0  # optimiser steps the recipe gave the run
    seconds: float = 0.0  # in the training passes; validation is not counted
    samples: int = 0
    best_epoch: int = 0
    best_score: float = math.inf
    best_state: dict | None = None  # on the CPU; None unless ``best`` was asked for and improved

    def last(self, validate: Callable[[], dict]) -> dict:
        """The last epoch's row; for a run of no epochs, the untrained model's validation."""
        return self.epochs[-1] if self.epochs else validate()

    def lowest(self, key: str, last: dict) -> float:
        """The smallest ``key`` over the epochs (``last``'s for a run of none)."""
        return min([row[key] for row in self.epochs] or [last[key]])

    def timing(self) -> dict:
        return {
            "train_seconds": self.seconds,
            "train_samples": self.samples,
            "samples_per_s": self.samples / self.seconds if self.seconds > 0 else None,
            "seconds_per_epoch": self.seconds / len(self.epochs) if self.epochs else None,
        }


def with_total(loss: torch.Tensor, parts: dict) -> tuple[torch.Tensor, dict]:
    """A model's ``loss(batch)`` (the loss, and its parts with their ``total``) as a step's
    result: the parts, and ``loss`` beside them, so that the row's ``train_loss`` is the total."""
    return loss, {**parts, "loss": parts["total"]}


def shuffled(n: int, batch_size: int, generator: torch.Generator, limit: int | None = None):
    """One epoch's row indices: a permutation drawn from ``generator`` (its only draw), the
    first ``limit`` of them when given, in batches of ``batch_size``."""
    return torch.randperm(n, generator=generator)[:limit].split(batch_size)


def fit(
    model: torch.nn.Module,
    recipe: Recipe,
    epoch_batches: Callable[[], Iterable[tuple[int, object]]],
    step: Callable[[object], tuple[torch.Tensor, dict]],
    *,
    steps_per_epoch: int,
    params=None,
    validate: Callable[[], dict] | None = None,
    best: str | None = None,
    run=None,
    log_prefix: str = "",
    callback: Callable[[int, dict], None] | None = None,
    device=None,
    desc: str = "train",
    show: tuple[str, ...] = (),
) -> Fit:
    """Train ``model`` in place for ``recipe.epochs``; return the epochs' rows and timing.

    ``epoch_batches()`` yields ``(samples, batch)`` for one epoch; ``step(batch)`` returns
    the loss to minimise and the figures (floats or 0-d tensors) whose sample-weighted
    means become the row's ``train_<name>``; ``validate()`` returns the row's held-out
    figures, named as the chapter reports them.  ``params`` (default: every parameter)
    are what the optimiser holds and the clipping measures.  ``best``: keep the weights of
    the epoch with the lowest row[best].  ``run`` (reap.core.tracking) receives each row,
    its names behind ``log_prefix``; ``show`` names the figures of each epoch's line.
    """
    params = list(model.parameters() if params is None else params)
    optimiser = make_optimiser(params, recipe.optimiser, recipe.lr, recipe.weight_decay)
    per_step = recipe.schedule_every == "step"
    steps = recipe.epochs * steps_per_epoch
    scheduler = make_lr_schedule(optimiser, recipe.lr_schedule, steps if per_step else recipe.epochs)
    if device is not None:
        model.to(device)
    out = Fit(steps=steps)
    with tqdm(total=steps, desc=desc, file=sys.stderr, mininterval=1.0, dynamic_ncols=True, leave=False) as bar:
        for epoch in range(1, recipe.epochs + 1):
            model.train()
            t0 = time.perf_counter()
            totals, n = _one_pass(epoch_batches(), step, optimiser, params, recipe.grad_clip, scheduler, per_step, bar)
            if scheduler is not None and not per_step:
                scheduler.step()
            out.seconds += time.perf_counter() - t0
            out.samples += n
            row = {"epoch": epoch, **{f"train_{k}": v / max(n, 1) for k, v in totals.items()}}
            row.update(validate() if validate is not None else {})
            out.epochs.append(row)
            if best is not None and row[best] < out.best_score:
                out.best_score, out.best_epoch = row[best], epoch
                out.best_state = {k: v.detach().cpu().clone() for k, v in model.state_dict().items()}
            if run is not None:
                run.log_metrics({f"{log_prefix}{k}": v for k, v in row.items() if k != "epoch"}, step=epoch)
            if show:
                shown = " ".join(f"{k} {row[k]:.5g}" for k in show if k in row)
                bar.write(f"[{desc}] epoch {epoch}/{recipe.epochs} {shown}", file=sys.stderr)
            if callback is not None:
                callback(epoch, row)  # may raise (optuna.TrialPruned) to stop early
    return out


def _one_pass(batches, step, optimiser, params, grad_clip, scheduler, per_step, bar) -> tuple[dict, int]:
    """One epoch's optimiser steps; the sample-weighted sums of the step's figures, and the samples."""
    totals: dict = {}
    n = 0
    for size, batch in batches:
        loss, parts = step(batch)
        optimiser.zero_grad(set_to_none=True)
        loss.backward()
        if grad_clip is not None:
            torch.nn.utils.clip_grad_norm_(params, float(grad_clip))
        optimiser.step()
        if scheduler is not None and per_step:
            scheduler.step()
        for k, v in parts.items():
            totals[k] = totals.get(k, 0.0) + size * float(v)
        n += size
        bar.update(1)
        bar.set_postfix(loss=f"{float(loss.detach()):.4g}", refresh=False)
    return totals, n
