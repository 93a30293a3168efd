"""Atomic checkpoint writes, so an interrupted job never leaves a half-written model.pt
that Snakemake (which only checks existence and mtime) would take as finished."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import torch


def _write_atomically(path, mode: str, write, **open_kwargs) -> None:
    """write(file) into a temporary file beside ``path``, fsync it, then os.replace it into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, mode, **open_kwargs) as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_torch_save(obj, path) -> None:
    """torch.save into a temporary file beside ``path``, then os.replace it into place."""
    _write_atomically(path, "wb", lambda fh: torch.save(obj, fh))


def atomic_write_text(text: str, path) -> None:
    """Same guarantee as atomic_torch_save, for JSON and other text outputs."""
    _write_atomically(path, "w", lambda fh: fh.write(text), encoding="utf-8")
