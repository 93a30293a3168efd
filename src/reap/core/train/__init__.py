"""The one training loop of every chapter (``loop``), the optimiser and schedule its settings
name (``optim``), and the frame of a training job: seeds, device, MLflow run, outputs (``job``).

A chapter keeps what is its own: its data and split, its model, its batches, the loss of one
batch and its validation figures.
"""

from reap.core.train.job import JobOptions, TrainingJob
from reap.core.train.loop import Fit, Recipe, fit, shuffled, with_total
from reap.core.train.optim import make_lr_schedule, make_optimiser

__all__ = [
    "Fit",
    "JobOptions",
    "Recipe",
    "TrainingJob",
    "fit",
    "make_lr_schedule",
    "make_optimiser",
    "shuffled",
    "with_total",
]
