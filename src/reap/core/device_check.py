"""The device check (`reap device-check`, `bash .ci/gpu`): does a profile's training work on a device?

Each chapter contributes one ``TrainingCase``: its model as the profile builds it and a
seeded synthetic batch of the shapes its training feeds (``training_case`` in each
chapter's benchmark module). For each case, on the device asked for:

- **steps**: a few optimiser steps with the optimiser the chapter trains with, the loss
  finite at every step;
- **repeat**: the same steps again from the same seed, in a new model, give the same losses
  and weights bit for bit (``reap.core.device`` holds a GPU to deterministic kernels; the CPU
  always repeats itself);
- **throughput**: training samples/s over timed windows after those steps (the device
  synchronised before the clock is read), and, on a GPU, the peak memory the steps allocated.

Numbers on a GPU are not the CPU's; what is checked is that a device repeats its own.  The
bundle check (reap.bundle.device_check) then exports a model trained on the device and
replays it on the CPU runner.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass

#: what a case's ``build`` returns: the model, one batch (a nested dict of CPU tensors, or one
#: tensor), and the loss of the model on that batch (a scalar tensor)
Built = tuple[object, object, Callable[[object, object], object]]


@dataclass(frozen=True)
class TrainingCase:
    """One chapter's training, as the profile builds it, on a synthetic batch."""

    name: str  # e.g. "ch5 ConvDP"
    build: Callable[[], Built]  # seeded: two calls build the same model and batch
    batch_size: int
    optimiser: str = "adamw"  # reap.core.train.optim.OPTIMISERS
    lr: float = 1e-4


def _synchronise(device) -> None:
    import torch

    if device.type == "cuda":
        torch.cuda.synchronize(device)


def train_case(case: TrainingCase, device, steps: int, seed: int = 0):
    """The case built from ``seed`` and trained ``steps`` steps on ``device``: (losses, model,
    one_step), where one_step takes a further step and returns its loss."""
    from reap.core.device import to_device
    from reap.core.seeding import seed_everything
    from reap.core.train.optim import make_optimiser

    seed_everything(seed)
    model, batch, loss_of = case.build()
    model = model.to(device)
    model.train()
    batch = to_device(batch, device)
    optimiser = make_optimiser(model.parameters(), case.optimiser, case.lr)

    def one_step():
        loss = loss_of(model, batch)
        optimiser.zero_grad(set_to_none=True)
        loss.backward()
        optimiser.step()
        return loss.detach()

    losses = [float(one_step()) for _ in range(steps)]
    return losses, model, one_step


def _weights_max_difference(a, b) -> float:
    import torch

    diffs = [
        float((p.detach() - q.detach()).abs().max()) if p.numel() else 0.0
        for p, q in zip(a.state_dict().values(), b.state_dict().values(), strict=True)
        if torch.is_tensor(p) and p.is_floating_point()
    ]
    return max(diffs, default=0.0)


def check_training(case: TrainingCase, device, steps: int = 3, seconds: float = 2.0, seed: int = 0) -> dict:
    """The case's steps, their repeat and its throughput on ``device`` (see the module docstring)."""
    import torch

    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats(device)
    losses, model, one_step = train_case(case, device, steps, seed)
    peak_mib = torch.cuda.max_memory_allocated(device) / 2**20 if device.type == "cuda" else None
    repeat_losses, repeat_model, _ = train_case(case, device, steps, seed)
    weights_difference = _weights_max_difference(model, repeat_model)
    del repeat_model
    _synchronise(device)
    samples, started = 0, time.perf_counter()
    while time.perf_counter() - started < seconds or samples == 0:
        one_step()  # queued on a GPU: the clock is read once the queue has run
        samples += case.batch_size
    _synchronise(device)
    elapsed = time.perf_counter() - started
    finite = all(math.isfinite(v) for v in losses)
    repeats = losses == repeat_losses and weights_difference == 0.0
    return {
        "case": case.name,
        "batch_size": case.batch_size,
        "parameters": int(sum(p.numel() for p in model.parameters())),
        "losses": losses,
        "repeat_losses": repeat_losses,
        "repeat_weights_max_difference": weights_difference,
        "finite": finite,
        "repeats": repeats,
        "train_samples_per_s": samples / elapsed,
        "peak_memory_mib": peak_mib,
        "ok": finite and repeats,
    }


def render(result: Mapping) -> str:
    """The check as Markdown: one row per case, then the bundle's replay."""
    lines = [
        f"## Device check on {result['device']} ({result['profile']}, {result['steps']} steps a case)",
        "",
        "| case | parameters | batch | losses finite | repeats exactly | samples/s | peak memory (MiB) | ok |",
        "|---|---:|---:|---|---|---:|---:|---|",
    ]
    for r in result["training"]:
        memory = "—" if r["peak_memory_mib"] is None else f"{r['peak_memory_mib']:.0f}"
        lines.append(
            f"| {r['case']} | {r['parameters']:,} | {r['batch_size']} | {'yes' if r['finite'] else '**no**'} "
            f"| {'yes' if r['repeats'] else '**no** (weights differ by ' + format(r['repeat_weights_max_difference'], '.2e') + ')'} "
            f"| {r['train_samples_per_s']:.1f} | {memory} | {'yes' if r['ok'] else '**no**'} |"
        )  # fmt: skip
    bundle = result.get("bundle")
    if bundle:
        verdict = "ok" if bundle["ok"] else "**failed**"
        lines += [
            "",
            (
                f"Bundle of {bundle['policy_id']}, trained {bundle['steps']} steps on {result['device']}, replayed by "
                f"the CPU runner: {bundle['observations']} observations, largest difference "
                f"{bundle['max_abs_error']:.2e} against a tolerance of {bundle['tolerance']:.2e}: {verdict}."
            ),
        ]
    lines += ["", f"**{'Passed' if result['ok'] else 'Failed'}.**"]
    return "\n".join(lines) + "\n"


def pick(names, preferred):
    """``preferred`` where the profile has it, else the profile's first: the case a chapter checks."""
    names = list(names)
    return preferred if preferred in names else names[0]
