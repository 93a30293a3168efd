"""The casing soil every mushroom scene stands on: one seeded noise field, its texture.

The texture makes motion and twist visible to an eye-in-hand camera; chapter 4 also
raises the same field into a visual relief for its depth camera.
"""

from __future__ import annotations

import functools

import cv2
import numpy as np

from reap.core.io import process_temp_file


@functools.lru_cache(maxsize=1)
def soil_noise() -> np.ndarray:
    """Smoothed noise in [0, 1] over the 1 m soil square (256 x 256), seeded once.

    One field serves both the soil's texture and its relief, so a raised crumb is also a
    lighter patch, as dry peat on the top of a lump is.
    """
    rng = np.random.default_rng(2023)
    size = 256
    noise = sum(
        cv2.resize(rng.random((n, n)).astype(np.float32), (size, size), interpolation=cv2.INTER_CUBIC) / k
        for n, k in ((8, 1.0), (32, 2.0), (128, 4.0))
    )
    return (noise - noise.min()) / (noise.max() - noise.min())


@functools.lru_cache(maxsize=1)
def soil_texture_path() -> str:
    """A fixed casing-soil texture (smoothed noise), so that motion and twist are visible.

    A uniform floor would make a twisting gripper's view constant; the real casing soil
    is lumpy.  The texture is the same in every episode (seeded once).
    """
    shade = 0.12 + 0.50 * soil_noise()
    rgb = np.stack([shade * 1.0, shade * 0.78, shade * 0.55], axis=-1)
    image = (rgb[:, :, ::-1] * 255).astype(np.uint8)
    return process_temp_file("reap_soil_", ".png", lambda path: cv2.imwrite(path, image))
