"""Checkpoints: written atomically, read back only when their format and version match.

An interrupted job never leaves a half-written model.pt that Snakemake (which only checks
existence and mtime) would take as finished, and a checkpoint of another chapter or an
older layout is refused with the file's name instead of failing somewhere inside a model.
"""

from __future__ import annotations

import torch

from reap.core.io import atomic_write


def atomic_torch_save(obj, path) -> None:
    """torch.save into a temporary file beside ``path``, then rename it into place."""
    atomic_write(path, lambda tmp: torch.save(obj, tmp))


def load_checkpoint(path, checkpoint_format: str, version: int) -> dict:
    """The checkpoint dict in ``path``, checked to be ``checkpoint_format`` at ``version``."""
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except OSError:
        raise  # missing or unreadable: the error names the file already
    except Exception as err:  # UnpicklingError, EOFError, RuntimeError (zip), ...: torch's name no file
        first = (str(err).strip().splitlines() or [""])[0]
        raise ValueError(
            f"{path}: not a readable checkpoint (corrupt, truncated or not written by torch.save):"
            f" {type(err).__name__}: {first}"
        ) from err
    if not isinstance(ckpt, dict) or ckpt.get("format") != checkpoint_format:
        raise ValueError(f"{path}: not a {checkpoint_format} checkpoint")
    if ckpt.get("format_version") != version:
        raise ValueError(f"{path}: checkpoint version {ckpt.get('format_version')}, expected {version}")
    return ckpt
