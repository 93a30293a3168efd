"""One place where every source of randomness is seeded.

Python's `random`, NumPy's global state and torch (CPU, and CUDA where present) are
seeded together, and torch is told to prefer deterministic kernels, so that the same
config and seed give the same numbers on the CPU.  Simulator randomness never uses the
global state: each episode draws from its own `numpy.random.Generator` made by
`episode_rng`, so evaluation episodes are identical for every variant.

A step that needs the same draws every time it runs (a validation loss's noise, a model's
initialisation) seeds torch inside ``forked_rng``, which restores every generator
``torch.manual_seed`` reseeds: the CPU's and each CUDA device's.  ``fork_rng(devices=[])``
restores the CPU's only, so on a GPU the training after each validation drew the same noise
again.
"""

from __future__ import annotations

import contextlib
import os
import random
import sys

import numpy as np


def seed_everything(seed: int, *, torch_threads: int | None = None) -> np.random.Generator:
    """Seed python, numpy and torch; return a fresh Generator for the caller's own draws."""
    seed = int(seed)
    os.environ["PYTHONHASHSEED"] = str(seed)
    random.seed(seed)
    np.random.seed(seed % (2**32))
    try:
        import torch
    except ImportError:  # data generation does not need torch
        pass
    else:
        torch.manual_seed(seed)
        if torch.cuda.is_available():
            torch.cuda.manual_seed_all(seed)
        prefer_deterministic_kernels(torch)
        if torch_threads is not None:
            torch.set_num_threads(int(torch_threads))
    return np.random.default_rng(seed)


@contextlib.contextmanager
def forked_rng(seed: int | None = None):
    """Inside: torch seeded with ``seed`` (when given); on exit, the CPU generator and every
    CUDA device's generator are as they were (``torch.manual_seed`` reseeds them all).

    CUDA's generators are forked once CUDA is in use (initialised); before that,
    ``torch.manual_seed`` only queues their seeding for when it starts, as it always has, and
    a CPU job on a GPU machine does not start CUDA here.
    """
    import torch

    in_use = torch.cuda.is_available() and torch.cuda.is_initialized()
    cuda = list(range(torch.cuda.device_count())) if in_use else []
    with torch.random.fork_rng(devices=cuda, device_type="cuda"):
        if seed is not None:
            torch.manual_seed(int(seed))
        yield


def prefer_deterministic_kernels(torch) -> None:
    """``torch.use_deterministic_algorithms(True, warn_only=True)``, without its import of
    torch._inductor (about 2.8 s on these CPUs, paid by every training and evaluation job).

    The public call sets two flags: the kernels' (``_C._set_deterministic_algorithms``) and
    inductor's, which only ``torch.compile`` reads. reap never compiles, so where inductor
    is not loaded the kernels' flag alone is set; where it is loaded (someone compiled),
    the public call sets both.
    """
    if "torch._inductor.config" in sys.modules or not hasattr(torch._C, "_set_deterministic_algorithms"):
        torch.use_deterministic_algorithms(True, warn_only=True)
    else:
        torch._C._set_deterministic_algorithms(True, warn_only=True)


def episode_rng(base_seed: int, episode_index: int) -> np.random.Generator:
    """The generator of one episode: a pure function of (base seed, episode index).

    SeedSequence spawning keeps episode streams independent of one another and of the
    number of episodes asked for, so episode 7 is the same episode in a 10-episode and
    in a 50-episode evaluation.
    """
    return np.random.default_rng(np.random.SeedSequence([int(base_seed), int(episode_index)]))


def derived_seed(seed: int, *tags: int) -> int:
    """A 63-bit seed for one purpose (stage, noise, split) derived from the run seed."""
    return int(np.random.SeedSequence([int(seed), *tags]).generate_state(2, np.uint64)[0] >> np.uint64(1))


def make_generator(seed: int, *tags: int):
    """A ``torch.Generator`` seeded for one purpose (see derived_seed)."""
    import torch

    return torch.Generator().manual_seed(derived_seed(seed, *tags))
