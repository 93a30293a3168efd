"""The interface a chapter implements for its bundles, and the parts they share."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass

import numpy as np
from torch import nn


class BundleExportError(ValueError):
    """A policy that cannot be bundled faithfully."""


@dataclass
class Graph:
    """One network of a bundle, exported as ``<stem>.onnx`` and ``<stem>.ts``."""

    stem: str
    module: nn.Module
    example: tuple
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    dynamic_axes: dict | None = None  # torch.onnx.export's: inputs whose length varies


class Adapter:
    """One chapter's side of a bundle.

    ``graph(policy)`` is an ``nn.Module`` from ``frames`` (1, T, C, H, W) float in [0, 1]
    (and ``proprio`` (1, T, P) raw features, where ``input_names`` has it) to ``actions``
    (1, H_a, A) in robot units; ``robots(eval_record, trials, max_seconds)`` yields one
    ``runner.Robot`` per evaluation trial, reset as the eager evaluation reset it, so
    outcomes pair trial by trial.
    """

    chapter: str
    trained_on: str  # for the model card
    input_names: tuple[str, ...] = ("frames",)

    def load(self, model_path) -> tuple[object, dict]:
        """(policy in eval mode, its checkpoint's meta)."""
        raise NotImplementedError

    def prepare(self, policy, eval_record: Mapping) -> None:
        """Set the policy up as its evaluation ran it (e.g. the denoising steps per plan)."""

    def check(self, policy) -> None:
        """Raise BundleExportError for a policy the runner would not reproduce."""

    def graph(self, policy) -> nn.Module:
        raise NotImplementedError

    def example_inputs(self, policy) -> tuple:
        raise NotImplementedError

    def graphs(self, policy) -> list[Graph]:
        """Every network the bundle holds; the first is ``policy`` (a diffusion policy adds its denoiser)."""
        return [Graph("policy", self.graph(policy), self.example_inputs(policy), self.input_names, ("actions",))]

    def spec(self, policy) -> dict:
        """{"control_hz", "inputs", "outputs", "standardisation", "observation", "action", "robot"}, and
        where the chapter has one, "controller" (the runner's law from output to command) and
        "sampler" (a diffusion policy's denoising loop)."""
        raise NotImplementedError

    def eager_controller(self, policy) -> Callable:
        """observation -> command through the trained policy, with ``reset()`` per episode.  A
        sampling policy's controller also has ``noise``: the chunk its latest step's plan
        started from, which the parity record keeps for the runner to start from."""
        raise NotImplementedError

    def robots(self, eval_record: Mapping, trials: int, max_seconds: float | None = None) -> Iterator:
        raise NotImplementedError

    def evaluation(self, eval_record: Mapping) -> dict:
        """The evaluation facts the manifest records: trials, seed, time limit."""
        raise NotImplementedError

    def eager_latency_ms(self, policy) -> float:
        raise NotImplementedError


def pinhole_intrinsics(fov_deg_vertical: float, width: int, height: int) -> dict:
    """fx, fy, cx, cy of a camera whose vertical field of view is ``fov_deg_vertical`` (pybullet's)."""
    fy = height / 2.0 / math.tan(math.radians(fov_deg_vertical) / 2.0)
    return {"width": width, "height": height, "fov_deg_vertical": fov_deg_vertical,
            "fx": fy, "fy": fy, "cx": width / 2.0, "cy": height / 2.0}  # fmt: skip


def standardisation(**arrays) -> dict:
    return {k: np.asarray(v, np.float64).reshape(-1).tolist() for k, v in arrays.items()}
