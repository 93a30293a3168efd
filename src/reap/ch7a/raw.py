"""robomimic's raw layout, as both sources give it: the check every reader of a raw file shares.

A raw file holds ``data.attrs["env_args"]`` and, per demonstration ``data/demo_N``, the
simulator ``states``, the ``actions`` and the ``model_file`` attribute (MuJoCo XML).
robomimic's downloads and reap's scripted demonstrations (``generate``) are both this.
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np

from reap.core.hdf5 import DatasetError


def demo_names(data: h5py.Group) -> list[str]:
    """demo_N names in numeric order (robomimic sorts them the same way)."""
    return sorted((k for k in data.keys() if k.startswith("demo_")), key=lambda k: int(k.split("_")[1]))


def raw_demo_names(path: str | Path, f: h5py.File) -> list[str]:
    """The demonstrations of the open raw file ``f``; DatasetError naming ``path`` if it is not one."""
    if "data" not in f:
        raise DatasetError(path, "no data/ group: not a robomimic dataset")
    if "env_args" not in f["data"].attrs:
        raise DatasetError(path, "data/ has no env_args attribute: not a robomimic dataset")
    names = demo_names(f["data"])
    if not names:
        raise DatasetError(path, "no data/demo_N groups")
    for name in names:
        g = f["data"][name]
        missing = [k for k in ("states", "actions") if k not in g]
        if missing or "model_file" not in g.attrs:
            raise DatasetError(path, f"data/{name} lacks {', '.join(missing or ['the model_file attribute'])}")
    return names


def terminal_dones(n: int) -> np.ndarray:
    """robomimic's ``dones`` of an n-step demonstration: 1 at its last step only."""
    dones = np.zeros(n, dtype=np.int64)
    dones[-1] = 1
    return dones
