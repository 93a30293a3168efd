"""Atomic checkpoint writes, so an interrupted job never leaves a half-written model.pt
that Snakemake (which only checks existence and mtime) would take as finished."""

from __future__ import annotations

import torch

from reap.io import atomic_write


def atomic_torch_save(obj, path) -> None:
    """torch.save into a temporary file beside ``path``, then rename it into place."""
    atomic_write(path, lambda tmp: torch.save(obj, tmp))
