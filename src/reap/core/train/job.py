"""The frame of one training job, the same for every chapter: before the data, the MLflow run,
the epochs, the outputs.

    job = TrainingJob("ch6", variant, seed, out_dir, threads=t["threads"], **options)
    ... the chapter's data, split and model (every draw after the seeding) ...
    with job.tracked(metrics, params=resolved, inputs={"train": paths}, tags=..., logged=...):
        fit = job.fit(model, recipe, batches, step, ...)
        ... the chapter's summary figures into ``metrics`` ...
        return job.save(model, metrics, lambda path: save_checkpoint(path, model, meta=...), ...)

The seeds are set when the job is made, before the chapter reads anything, so every draw
(the split, the initialisation, the batch order) follows from the seed alone; the run opens
after the model is built, so its provenance and parameters describe what actually trains.
"""

from __future__ import annotations

import contextlib
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypedDict

import torch

from reap.core.device import describe, resolve_device
from reap.core.io import atomic_write_text
from reap.core.seeding import seed_everything
from reap.core.tracking import maybe_tracked_run
from reap.core.train.loop import Fit, Recipe, fit


class JobOptions(TypedDict, total=False):
    """What a caller (the CLI, a tuning trial) says about a training job beyond its data and spec."""

    callback: Callable | None  # after every epoch with (epoch, row); raising stops it, the run ends KILLED
    track: bool  # False: nothing reaches MLflow (the outputs are written all the same)
    job: str  # the MLflow run's job tag: "train", or a tuning trial's
    run_name: str | None


class TrainingJob:
    """One chapter's training of one variant and seed (see the module docstring)."""

    def __init__(
        self,
        chapter: str,
        variant: str,
        seed: int,
        out_dir,
        *,
        threads: int,
        callback: Callable | None = None,
        track: bool = True,
        job: str = "train",
        run_name: str | None = None,
        device: str | None = None,
    ):
        self.started = time.perf_counter()
        self.chapter, self.variant, self.seed = chapter, variant, seed
        self.callback, self.track, self.job, self.run_name = callback, track, job, run_name
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        seed_everything(seed, torch_threads=threads)
        # REAP_DEVICE (config `device`), unless the chapter names where the job runs
        self.device = torch.device(device) if device else resolve_device()
        self.run = None

    @contextlib.contextmanager
    def tracked(self, metrics: dict, *, params: dict, inputs: dict, tags: dict | None = None, logged=None):
        """The job's MLflow run (reap.core.tracking): ``params`` recorded and hashed, ``inputs``
        digested into the provenance that ``metrics`` and the checkpoint carry, ``tags`` set,
        ``logged`` (data sizes, parameter counts) logged as parameters beside ``params``."""
        with maybe_tracked_run(
            self.track,
            chapter=self.chapter,
            variant=self.variant,
            seed=self.seed,
            job=self.job,
            params=params,
            run_name=self.run_name,
            inputs=inputs,
        ) as run:
            self.run = run
            metrics["provenance"] = run.provenance
            if tags:
                run.set_tags(tags)
            if logged:
                run.log_params(logged)
            yield run

    def fit(self, model: torch.nn.Module, recipe: Recipe, epoch_batches, step, **kwargs) -> Fit:
        """``reap.core.train.loop.fit`` on the job's device, logging to its run, calling its callback."""
        kwargs.setdefault("callback", self.callback)
        return fit(model, recipe, epoch_batches, step, run=self.run, device=self.device, **kwargs)

    @property
    def device_name(self) -> str:
        return describe(self.device)

    def seconds(self) -> float:
        return time.perf_counter() - self.started

    def save(
        self,
        model: torch.nn.Module,
        metrics: dict,
        write_model: Callable[[Path], None],
        *,
        best: Fit | None = None,
        summary: dict | None = None,
        spec: dict | None = None,
    ) -> dict:
        """``model.pt`` (``write_model(path)``, with the weights on the CPU: a checkpoint loads
        anywhere, a robot's CPU included; ``best``'s best epoch's weights when it kept them) and
        ``train_metrics.json``, both atomic; then ``summary`` metrics, both files and ``spec``
        (as spec.json) to the run.  Returns ``metrics`` with the two paths and the run's id."""
        model.to("cpu")
        if best is not None and best.best_state is not None:
            model.load_state_dict(best.best_state)
        model_path, metrics_path = self.out_dir / "model.pt", self.out_dir / "train_metrics.json"
        write_model(model_path)
        atomic_write_text(metrics_path, json.dumps(metrics, indent=2, sort_keys=True) + "\n")
        if summary:
            self.run.log_metrics(summary)
        self.run.log_checkpoint(model_path)
        self.run.log_artifact(metrics_path)
        if spec is not None:
            self.run.log_dict(spec, "spec.json")
        return {
            **metrics,
            "model_path": str(model_path),
            "metrics_path": str(metrics_path),
            "run_id": getattr(self.run, "run_id", None),
        }
