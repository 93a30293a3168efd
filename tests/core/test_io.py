"""Atomic writes (reap.core.io): a failed write, a full disk among them, leaves nothing a rerun
would trust, and says which output it was."""

import errno
import os

import numpy as np
import pytest

from reap.core import io


def _full_disk(*_args, **_kwargs):
    raise OSError(errno.ENOSPC, "No space left on device")


def test_a_full_disk_names_the_output_and_leaves_nothing(tmp_path):
    out = tmp_path / "run" / "eval.json"

    def write(tmp):
        with open(tmp, "w") as fh:
            fh.write('{"successes": [1, 0')  # half a record, then the disk is full
        _full_disk()

    with pytest.raises(OSError, match=r"eval.json: No space left on device \(nothing was written to it\)") as caught:
        io.atomic_write(out, write)
    assert caught.value.errno == errno.ENOSPC
    assert not out.exists() and os.listdir(out.parent) == []


def test_a_full_disk_at_fsync_keeps_the_previous_output(tmp_path, monkeypatch):
    out = tmp_path / "trace.npz"
    io.write_trace_atomic(out, {"x": np.arange(3)})
    before = out.read_bytes()
    monkeypatch.setattr(os, "fsync", _full_disk)
    with pytest.raises(OSError, match="trace.npz"):
        io.write_trace_atomic(out, {"x": np.arange(5)})
    assert out.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == ["trace.npz"]


def test_an_interrupted_write_leaves_no_temporary_file(tmp_path):
    def interrupted(tmp):
        open(tmp, "w").close()
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        io.atomic_write(tmp_path / "a.md", interrupted)
    assert list(tmp_path.iterdir()) == []
