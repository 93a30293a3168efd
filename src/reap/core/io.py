"""Atomic file writes: a reader, or a rerun after an interrupted job, never sees half a file.

Snakemake trusts an output that exists, so every output of reap is written to a temporary
file beside its final path, flushed to disk, and renamed into place in one step.
"""

from __future__ import annotations

import atexit
import contextlib
import hashlib
import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write(path: str | os.PathLike, write: Callable[[str], None]) -> None:
    """Call ``write(tmp_path)``, then fsync and rename ``tmp_path`` onto ``path``.

    The temporary file sits in the same directory (so the rename is atomic) and keeps
    ``path``'s suffix, because writers such as ``np.savez`` append their own otherwise.
    On any error, the temporary file is removed and ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the file the usual mode
        os.replace(tmp, path)
    except OSError as error:
        _remove_quietly(tmp)
        # A full disk (ENOSPC) or a quota names no file of its own: say which output failed,
        # and that nothing of it was left for a rerun to trust.
        raise OSError(error.errno, f"{path}: {error.strerror or error} (nothing was written to it)") from error
    except BaseException:
        _remove_quietly(tmp)
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    atomic_write(path, lambda tmp: Path(tmp).write_text(text, encoding="utf-8"))


def process_temp_file(prefix: str, suffix: str, write: Callable[[str], None]) -> str:
    """A temporary file that lives as long as this process: ``write(path)`` fills it, and it is
    removed at exit.  For generated URDFs, meshes and textures that PyBullet loads by path."""
    fd, path = tempfile.mkstemp(prefix=prefix, suffix=suffix)
    os.close(fd)
    atexit.register(_remove_quietly, path)
    write(path)
    return path


def _remove_quietly(path: str) -> None:
    with contextlib.suppress(OSError):
        os.unlink(path)


def file_digest(path) -> str:
    """SHA-256 of a file's bytes (hex): the identity of a data file, whatever its name or mtime."""
    with open(path, "rb") as handle:
        return hashlib.file_digest(handle, "sha256").hexdigest()


def write_json_atomic(path: str | os.PathLike, payload: dict) -> None:
    atomic_write_text(path, json.dumps(payload, indent=2, sort_keys=True))


def write_trace_atomic(path: str | os.PathLike, trace: dict) -> None:
    atomic_write(path, lambda tmp: np.savez(tmp, **trace))
