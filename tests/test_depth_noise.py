"""Depth corruption sits on edges and nowhere else."""

import numpy as np

from reap.envs.mushroom_pick import noisy_depth


def test_noise_is_confined_to_a_band_around_depth_edges():
    depth = np.full((61, 89), 0.20, np.float32)
    depth[20:40, 30:60] = 0.10  # a box nearer the camera
    noisy = noisy_depth(depth, depth_range=0.3, rng=np.random.default_rng(0), std=0.1, dropout=0.3)
    clean = np.clip(depth / 0.3, 0, 1)
    changed = np.abs(noisy - clean) > 1e-6
    assert changed.sum() > 20
    far_from_edges = np.ones_like(changed)
    far_from_edges[16:44, 26:64] = False  # the box's border, widened
    far_from_edges[22:38, 32:58] = True  # the box's inside
    assert not changed[far_from_edges].any()
    assert (noisy == 0).any()  # holes, as a structured-light sensor leaves
