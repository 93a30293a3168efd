"""Where a job's models run: config `device` (cpu | cuda | auto).

The workflow hands it to every job as REAP_DEVICE (rules/common.smk), the way it hands
MLFLOW_TRACKING_URI: a place to run, not part of what is computed, so changing it reruns
nothing. Simulation always runs on the CPU; only networks and their batches move.

Determinism: on the CPU the same config and seed give the same numbers, bit for bit. On
a GPU, cuDNN is held to deterministic algorithms (no autotuning), TF32 is off and cuBLAS
gets the fixed workspace torch needs for reproducible matmuls, so one GPU model and
driver repeat themselves; numbers still differ from the CPU's and between GPU models,
and the few ops torch has no deterministic kernel for only warn
(torch.use_deterministic_algorithms(warn_only=True), reap.core.seeding).
"""

from __future__ import annotations

import os

DEVICES = ("cpu", "cuda", "auto")
ENV = "REAP_DEVICE"


def device_name(requested: str | None = None) -> str:
    """The device a job asked for: REAP_DEVICE when set (the config's `device`), else
    ``requested`` (a spec's own setting), else cpu."""
    name = os.environ.get(ENV) or requested or "cpu"
    if name not in DEVICES:
        raise ValueError(f"device must be one of {DEVICES}, got {name!r} (from {ENV} or the spec)")
    return name


def resolve_device(requested: str | None = None):
    """The torch.device to run on; a cuda request without a GPU is an error, auto falls back
    to the CPU."""
    import torch

    name = device_name(requested)
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cuda":
        if not torch.cuda.is_available():
            raise RuntimeError(f"device is 'cuda' but torch sees no CUDA device ({ENV}={os.environ.get(ENV)!r})")
        deterministic_cuda()
    return torch.device(name)


def deterministic_cuda() -> None:
    """The flags torch offers for repeatable GPU numbers (see the module docstring)."""
    import torch

    # Read when cuBLAS creates its handle: before the first matmul on the device.
    os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
    torch.backends.cudnn.deterministic = True
    torch.backends.cudnn.benchmark = False
    torch.backends.cuda.matmul.allow_tf32 = False
    torch.backends.cudnn.allow_tf32 = False


def describe(device) -> str:
    """'cpu', or the GPU's name: what a benchmark or a training record says it ran on."""
    import torch

    if getattr(device, "type", str(device)) == "cuda":
        return f"cuda ({torch.cuda.get_device_name(device)})"
    return "cpu"


def module_device(module):
    """The device a network's weights are on (its first parameter's, else its first buffer's);
    the CPU for one without tensors, or for an object that is not a torch module."""
    import torch

    tensors = getattr(module, "parameters", None), getattr(module, "buffers", None)
    for tensors_of in tensors:
        if callable(tensors_of):
            for tensor in tensors_of():
                return tensor.device
    return torch.device("cpu")


def evaluated_on(model=None) -> str:
    """What an evaluation record says it ran on: ``describe`` of ``model``'s device; "cpu"
    without a model (a scripted expert or baseline computes on the CPU)."""
    return describe(module_device(model)) if model is not None else "cpu"


class OnDevice:
    """A batch source (``len`` and ``batch(rows)`` -> dict of tensors) whose batches arrive
    on ``device``."""

    def __init__(self, batches, device):
        self.batches, self.device = batches, device

    def __len__(self) -> int:
        return len(self.batches)

    def batch(self, rows):
        return to_device(self.batches.batch(rows), self.device)


def to_device(batch, device):
    """Every tensor of a (nested) dict of tensors on ``device``."""
    if isinstance(batch, dict):
        return {key: to_device(value, device) for key, value in batch.items()}
    return batch.to(device)
