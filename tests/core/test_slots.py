"""The slot figures' patch arithmetic (reap.core.slots)."""

import numpy as np

from reap.core.slots import patch_centres, top_patches


def test_patch_centres_are_row_major_pixel_centres():
    # a 2 x 3 grid of 7-px patches: patch 4 is row 1, column 1
    centres = patch_centres([0, 4, 5], grid=(2, 3), size=7)
    np.testing.assert_allclose(centres, [[3.0, 3.0], [10.0, 10.0], [17.0, 10.0]])


def test_top_patches_rank_one_slots_mass():
    plan = np.array([[0.1, 0.0], [0.4, 0.2], [0.3, 0.5]])
    assert top_patches(plan, 0, 2).tolist() == [1, 2] and top_patches(plan, 1, 1).tolist() == [2]
