"""An inter-process lock beside a SQLite tracking database.

Snakemake runs training and evaluation jobs in parallel, each opening the same MLflow
SQLite file.  SQLite serialises writers itself, but MLflow's first-use schema migration
and concurrent writes can still surface as "database is locked"; taking an exclusive
``fcntl.flock`` around every short DB access removes the contention entirely.
The lock is held per call (create run, log a batch, ...), never for a whole job.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import threading
from pathlib import Path

_local = threading.local()


@contextlib.contextmanager
def file_lock(lock_path: str | os.PathLike | None):
    """Exclusive flock on ``lock_path``; a no-op for None.  Re-entrant within a thread."""
    if lock_path is None:
        yield
        return
    key = os.path.abspath(lock_path)
    held = getattr(_local, "held", None)
    if held is None:
        held = _local.held = {}
    if held.get(key, 0):
        held[key] += 1
        try:
            yield
        finally:
            held[key] -= 1
        return
    Path(key).parent.mkdir(parents=True, exist_ok=True)
    with open(key, "a+") as fh:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
        held[key] = 1
        try:
            yield
        finally:
            held[key] = 0
            fcntl.flock(fh.fileno(), fcntl.LOCK_UN)
