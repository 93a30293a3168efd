"""Where models run: config `device` through REAP_DEVICE, and what a request without a GPU gives."""

import pytest
import torch

from reap.core.device import ENV, OnDevice, device_name, resolve_device


def test_the_workflow_setting_wins_over_a_spec_and_cpu_is_the_default(monkeypatch):
    monkeypatch.delenv(ENV, raising=False)
    assert device_name(None) == "cpu" and device_name("auto") == "auto"
    monkeypatch.setenv(ENV, "cuda")
    assert device_name("cpu") == "cuda"


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the fallback of a machine without a GPU")
def test_auto_falls_back_to_the_cpu_and_cuda_without_a_gpu_is_an_error(monkeypatch):
    monkeypatch.setenv(ENV, "auto")
    assert resolve_device().type == "cpu"
    monkeypatch.setenv(ENV, "cuda")
    with pytest.raises(RuntimeError, match="torch sees no CUDA device"):
        resolve_device()


def test_an_unknown_device_is_named(monkeypatch):
    monkeypatch.setenv(ENV, "tpu")
    with pytest.raises(ValueError, match="'tpu'"):
        resolve_device()


def test_batches_arrive_on_the_device_nested_dicts_included():
    class Source:
        def __len__(self):
            return 3

        def batch(self, rows):
            return {"images": {"agentview": torch.zeros(len(rows), 2)}, "actions": torch.ones(len(rows), 7)}

    batch = OnDevice(Source(), torch.device("cpu")).batch([0, 2])
    assert batch["images"]["agentview"].shape == (2, 2) and batch["actions"].device.type == "cpu"
