"""Checkpoints that cannot be read are refused with the file's name."""

from __future__ import annotations

import pytest
import torch

from reap.core.checkpoint import atomic_torch_save, load_checkpoint


@pytest.mark.parametrize("content", [b"\x00\x13 not a checkpoint " * 8, b"", b"hello"])
def test_a_corrupt_checkpoint_is_named(tmp_path, content):
    path = tmp_path / "model.pt"
    path.write_bytes(content)
    with pytest.raises(ValueError, match=r"model\.pt: not a readable checkpoint"):
        load_checkpoint(path, "reap-test", 1)


def test_a_truncated_checkpoint_is_named(tmp_path):
    path = tmp_path / "model.pt"
    atomic_torch_save({"format": "reap-test", "format_version": 1, "w": torch.zeros(256)}, path)
    assert load_checkpoint(path, "reap-test", 1)["w"].shape == (256,)
    path.write_bytes(path.read_bytes()[:200])
    with pytest.raises(ValueError, match=r"model\.pt: not a readable checkpoint") as info:
        load_checkpoint(path, "reap-test", 1)
    assert info.value.__cause__ is not None  # torch's own error stays attached


def test_a_missing_checkpoint_keeps_its_own_error(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_checkpoint(tmp_path / "gone.pt", "reap-test", 1)
