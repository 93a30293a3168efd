"""Validation draws the same noise every epoch and leaves the training's generators as they were,
the CUDA ones included (stood in for here by CPU generators: no GPU is needed)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from reap.ch5.loops import validation_loss
from reap.core.nn.fit import mean_loss
from reap.core.seeding import forked_rng

pytestmark = pytest.mark.numerics


class FakeCuda:
    """Two 'CUDA devices' whose generators torch.manual_seed reseeds and fork_rng saves and restores."""

    def __init__(self, monkeypatch, devices: int = 2):
        self.generators = [torch.Generator().manual_seed(100 + i) for i in range(devices)]
        monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
        monkeypatch.setattr(torch.cuda, "is_initialized", lambda: True)  # a training on the GPU started it
        monkeypatch.setattr(torch.cuda, "device_count", lambda: devices)
        monkeypatch.setattr(torch.cuda, "get_rng_state", lambda device="cuda": self._gen(device).get_state())
        monkeypatch.setattr(
            torch.cuda, "set_rng_state", lambda state, device="cuda": self._gen(device).set_state(state)
        )
        monkeypatch.setattr(torch.cuda, "manual_seed_all", lambda seed: [g.manual_seed(seed) for g in self.generators])

    def _gen(self, device) -> torch.Generator:
        return self.generators[0 if device == "cuda" else int(device)]

    def noise(self, device: int = 0) -> torch.Tensor:
        """What a training step on the device would draw next (a DP's noise and timesteps)."""
        return torch.randn(4, generator=self.generators[device])


class NoisyPolicy(torch.nn.Module):
    """A loss that draws from torch's global generator, as Diffusion Policy's does."""

    def __init__(self):
        super().__init__()
        self.w = torch.nn.Parameter(torch.zeros(1))

    def loss(self, batch):
        loss = ((self.w - torch.randn(len(batch["x"]))) ** 2).mean()
        return loss, {"total": float(loss)}


class Windows:
    def __len__(self) -> int:
        return 6

    def batch(self, rows):
        return {"x": torch.zeros(len(np.asarray(rows)))}


VALIDATIONS = {
    "chapters 7a and 7b (core.nn.fit)": lambda: mean_loss(NoisyPolicy(), Windows(), 4, seed=5),
    "chapter 5 (ch5.loops)": lambda: validation_loss(NoisyPolicy(), Windows(), seed=5, batch_size=4)["total"],
}


@pytest.mark.parametrize("validate", VALIDATIONS.values(), ids=VALIDATIONS.keys())
def test_validation_restores_every_generator_it_reseeds(validate, monkeypatch):
    cuda = FakeCuda(monkeypatch)
    torch.manual_seed(0)
    cpu_before = torch.get_rng_state()
    cuda_before = [g.get_state() for g in cuda.generators]
    first = validate()
    assert torch.equal(torch.get_rng_state(), cpu_before)
    assert all(torch.equal(g.get_state(), s) for g, s in zip(cuda.generators, cuda_before, strict=True))
    # two epochs: the training draws after each validation differ, the validations do not
    after_first = cuda.noise()
    again = validate()
    after_second = cuda.noise()
    assert again == first
    assert not torch.equal(after_first, after_second)


def test_forked_rng_seeds_inside_and_restores_the_cpu_and_every_cuda_device(monkeypatch):
    cuda = FakeCuda(monkeypatch, devices=3)
    expected = [torch.randn(4, generator=torch.Generator().set_state(g.get_state())) for g in cuda.generators]
    with forked_rng(7):
        inside = torch.randn(2)
        assert all(torch.equal(cuda.noise(d), torch.randn(4, generator=torch.Generator().manual_seed(7)))
                   for d in range(3))  # fmt: skip
    with forked_rng(7):
        assert torch.equal(torch.randn(2), inside)
    assert all(torch.equal(cuda.noise(d), expected[d]) for d in range(3))
