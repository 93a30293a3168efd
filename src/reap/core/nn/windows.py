"""Training windows as index arrays into a set of demonstrations stored end to end.

A window of demonstration d at step t holds the frames t - T_obs + 1 ... t and the actions
from the oldest of those frames on, ``action_horizon`` of them: the head's time alignment
(``reap.core.nn.heads.base``).  Like robomimic's ``SequenceDataset`` (``pad_frame_stack``,
``pad_seq_length``), frames before a demonstration's start repeat its first frame and
actions after its end repeat its last action, so every step of every demonstration is
a window.  ``demos`` needs ``starts`` and ``ends`` (first row, one past the last row, per
demonstration).
"""

from __future__ import annotations

import numpy as np


def evenly_spaced(n: int, count: int) -> np.ndarray:
    """Up to ``count`` distinct indices spread evenly over 0 .. n-1, both ends included."""
    return np.unique(np.linspace(0, n - 1, num=min(int(count), n)).round().astype(int))


def window_indices(demos, obs_horizon: int, action_horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """(W, obs_horizon) frame rows and (W, action_horizon) action rows, one window per step."""
    obs_rows, act_rows = [], []
    for start, end in zip(demos.starts, demos.ends, strict=True):
        t = np.arange(start, end)
        first = t[:, None] - (obs_horizon - 1) + np.arange(obs_horizon)[None]
        obs_rows.append(np.clip(first, start, end - 1))
        acts = first[:, :1] + np.arange(action_horizon)[None]
        act_rows.append(np.clip(acts, start, end - 1))
    return np.concatenate(obs_rows), np.concatenate(act_rows)
