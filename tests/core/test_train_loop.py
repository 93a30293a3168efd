"""The one training loop (reap.core.train): the order of an epoch's parts, the best epoch's
weights, the two schedules, and that the loop itself draws no random number."""

from __future__ import annotations

import json

import pytest
import torch

from reap.core.train import Recipe, TrainingJob, fit, shuffled, with_total

pytestmark = pytest.mark.numerics


class Line(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.w = torch.nn.Parameter(torch.zeros(1))

    def loss(self, batch):
        loss = ((self.w - batch) ** 2).mean()
        return loss, {"total": float(loss.detach()), "w": float(self.w.detach())}


class Run:
    """Stands in for a reap.core.tracking run handle."""

    def __init__(self):
        self.logged, self.provenance = [], {"inputs": {}}

    def log_metrics(self, metrics, step=None):
        self.logged.append((step, dict(metrics)))

    log_checkpoint = log_artifact = log_dict = lambda self, *a, **k: None  # noqa: E731


def _batches(n: int = 6, batch_size: int = 2, seed: int = 0):
    targets, order = torch.arange(n, dtype=torch.float32), torch.Generator().manual_seed(seed)
    return lambda: ((len(rows), targets[rows]) for rows in shuffled(n, batch_size, order))


def test_an_epoch_validates_logs_and_only_then_calls_back_which_may_stop_it():
    model, run, seen = Line(), Run(), []

    def validate():
        seen.append("validate")
        return {"val_loss": float(model.w.detach())}

    def callback(epoch, row):
        seen.append(("callback", epoch, sorted(row), len(run.logged)))
        if epoch == 2:
            raise RuntimeError("pruned")

    with pytest.raises(RuntimeError, match="pruned"):
        fit(model, Recipe(epochs=5, lr=0.1), _batches(), lambda b: with_total(*model.loss(b)), steps_per_epoch=3,
            validate=validate, run=run, log_prefix="stage/", callback=callback)  # fmt: skip
    rows = ["epoch", "train_loss", "train_total", "train_w", "val_loss"]
    assert seen == ["validate", ("callback", 1, rows, 1), "validate", ("callback", 2, rows, 2)]
    assert [step for step, _ in run.logged] == [1, 2]
    assert sorted(run.logged[0][1]) == ["stage/train_loss", "stage/train_total", "stage/train_w", "stage/val_loss"]


def test_rows_are_sample_weighted_means_and_the_total_is_the_train_loss():
    model = Line()
    out = fit(model, Recipe(epochs=2, lr=0.0), _batches(n=5, batch_size=2), lambda b: with_total(*model.loss(b)),
              steps_per_epoch=3)  # fmt: skip
    assert out.samples == 10 and out.steps == 6
    # w stays 0 (lr 0): the mean of (0 - t)^2 over t = 0..4, whatever the batches
    assert out.epochs[0]["train_loss"] == out.epochs[0]["train_total"] == pytest.approx(6.0)


def test_best_keeps_the_lowest_epochs_weights_on_the_cpu():
    model, scores = Line(), iter([3.0, 1.0, 2.0])
    out = fit(model, Recipe(epochs=3, lr=0.5), _batches(), lambda b: model.loss(b), steps_per_epoch=3,
              validate=lambda: {"score": next(scores), "w": float(model.w.detach())}, best="score")  # fmt: skip
    assert (out.best_epoch, out.best_score) == (2, 1.0)
    assert float(out.best_state["w"]) == out.epochs[1]["w"] != float(model.w.detach())
    assert out.lowest("score", out.epochs[-1]) == 1.0


@pytest.mark.parametrize(("every", "steps"), [("step", 6), ("epoch", 2)])
def test_the_cosine_counts_optimiser_steps_or_epochs(every, steps, monkeypatch):
    made = []
    cosine = torch.optim.lr_scheduler.CosineAnnealingLR

    class Counted(cosine):
        def __init__(self, optimizer, T_max):
            made.append(self)
            self.calls = 0
            super().__init__(optimizer, T_max=T_max)

        def step(self, *a, **k):
            self.calls += 1
            return super().step(*a, **k)

    monkeypatch.setattr(torch.optim.lr_scheduler, "CosineAnnealingLR", Counted)
    model = Line()
    recipe = Recipe(epochs=2, lr=1.0, optimiser="adamw", lr_schedule="cosine", schedule_every=every)
    fit(model, recipe, _batches(), lambda b: model.loss(b), steps_per_epoch=3)
    (schedule,) = made
    assert schedule.T_max == steps and schedule.calls == 1 + steps  # one step when it is made
    assert schedule.optimizer.param_groups[0]["lr"] == pytest.approx(0.0, abs=1e-12)


def test_the_loop_draws_no_random_number_and_clips_only_when_asked(monkeypatch):
    clipped = []
    original = torch.nn.utils.clip_grad_norm_
    monkeypatch.setattr(torch.nn.utils, "clip_grad_norm_", lambda p, n: clipped.append(n) or original(p, n))
    torch.manual_seed(0)
    before = torch.get_rng_state()
    model = Line()
    fit(model, Recipe(epochs=2, lr=0.1), _batches(), lambda b: model.loss(b), steps_per_epoch=3)
    assert torch.equal(torch.get_rng_state(), before) and clipped == []
    fit(model, Recipe(epochs=1, lr=0.1, grad_clip=0.5), _batches(), lambda b: model.loss(b), steps_per_epoch=3)
    assert clipped == [0.5] * 3


def test_a_job_writes_the_best_weights_and_its_metrics(tmp_path):
    job = TrainingJob("ch0", "line", 3, tmp_path / "out", threads=1, track=False, device="cpu")
    model, scores, metrics = Line(), iter([1.0, 2.0]), {"chapter": "ch0"}
    with job.tracked(metrics, params={"lr": 0.5}, inputs={}):
        out = job.fit(model, Recipe(epochs=2, lr=0.5), _batches(), lambda b: model.loss(b), steps_per_epoch=3,
                      validate=lambda: {"score": next(scores)}, best="score")  # fmt: skip
        result = job.save(model, metrics, lambda path: torch.save(model.state_dict(), path), best=out)
    assert float(torch.load(result["model_path"])["w"]) == float(out.best_state["w"])
    assert json.loads((tmp_path / "out" / "train_metrics.json").read_text())["chapter"] == "ch0"
    assert result["run_id"] is None and "provenance" in metrics
