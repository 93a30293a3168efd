"""The target pixel of chapter 7b: tracked across frames, and given to a policy three ways.

The thesis gives the target once, as the image coordinates of a point near the target
mushroom's centre in the first eye-in-hand frame, and follows it with OpenCV's Boosting
tracker (Grabner et al. 2006), so the pixel a policy sees drifts as a real tracker's does.
``TargetTracker`` wraps ``cv2.legacy.TrackerBoosting`` around a square box centred on that
pixel.  The Boosting tracker itself almost never admits failure: once the cap leaves the
image it keeps reporting a box on whatever texture is left.  So loss of track is also
declared when the patch under the box stops resembling the patch under it one frame
before (normalised cross-correlation below ``min_similarity``), or the tracker's box
leaves the image; a lost track stays lost, and its pixel stays where it was last seen.

The three goal-conditioning modes (thesis §7.3):

- ``draw_cross``: the pixel painted on the RGB image as a red cross ("pixel drawn");
- ``normalised_pixel``: the pixel as coordinates in [-1, 1], concatenated after the image
  embedding ("pixel coordinates");
- ``distance_map``: an extra image channel I(i, j) = exp(-alpha * dist((i, j), target))
  (eq. 7.9), with the distance in pixels ("distance map").
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass

import cv2
import numpy as np

RED = (255, 0, 0)
WHITE = (255, 255, 255)  # the cross of "DP without frames", on a black image


@dataclass(frozen=True)
class TrackedPixel:
    """One frame's target pixel (u across, v down, in pixels) and whether the track still holds."""

    pixel: tuple[float, float]
    tracking: bool
    similarity: float  # NCC of the box's patch with the previous frame's (1: identical)


def _box_around(pixel, size: int, width: int, height: int) -> tuple[int, int, int, int]:
    """A ``size`` x ``size`` box centred on ``pixel``, shifted to lie inside the image."""
    size = int(min(size, width, height))
    x = int(round(pixel[0] - size / 2))
    y = int(round(pixel[1] - size / 2))
    return min(max(x, 0), width - size), min(max(y, 0), height - size), size, size


def _gray_patch(rgb: np.ndarray, box) -> np.ndarray:
    x, y, w, h = box
    return cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY)[y : y + h, x : x + w]


def _similarity(a: np.ndarray, b: np.ndarray) -> float:
    """Normalised cross-correlation of two equal-sized patches; 0 where either is flat."""
    if a.shape != b.shape or a.size == 0 or a.std() < 1e-6 or b.std() < 1e-6:
        return 0.0
    return float(cv2.matchTemplate(a, b, cv2.TM_CCOEFF_NORMED)[0, 0])


def seed_tracker_noise(seed: int) -> None:
    """Seed the C library's ``rand()``, which OpenCV's Boosting tracker draws from (its Haar
    features at ``init``, its online boosting at every ``update``; opencv_contrib's
    tracking/src/feature.cpp and onlineBoosting.cpp).  That state belongs to the process, so
    without this a trial's tracked pixel would depend on every tracker that ran before it."""
    ctypes.CDLL(None).srand(int(seed) & 0xFFFFFFFF)


class TargetTracker:
    """The target pixel followed from frame to frame by OpenCV's Boosting tracker.

    ``TargetTracker(first_rgb, pixel)`` starts the track on the first frame (uint8 RGB,
    (H, W, 3)); ``update(rgb)`` returns the pixel in the next frame.  The pixel is the
    centre of the tracker's box.
    """

    def __init__(self, first_rgb: np.ndarray, pixel, box_size: int = 14, min_similarity: float = 0.3):
        if first_rgb.ndim != 3 or first_rgb.shape[2] != 3 or first_rgb.dtype != np.uint8:
            raise ValueError(f"expected a uint8 RGB image (H, W, 3), got {first_rgb.dtype} {first_rgb.shape}")
        self.height, self.width = first_rgb.shape[:2]
        if not (0 <= pixel[0] < self.width and 0 <= pixel[1] < self.height):
            raise ValueError(f"target pixel {tuple(pixel)} lies outside the {self.width}x{self.height} image")
        self.min_similarity = float(min_similarity)
        box = _box_around(pixel, box_size, self.width, self.height)
        self._tracker = cv2.legacy.TrackerBoosting_create()
        self._tracker.init(cv2.cvtColor(np.ascontiguousarray(first_rgb), cv2.COLOR_RGB2BGR), box)
        self._patch = _gray_patch(first_rgb, box)
        self.pixel = (float(pixel[0]), float(pixel[1]))
        self.tracking = True

    def update(self, rgb: np.ndarray) -> TrackedPixel:
        if not self.tracking:
            return TrackedPixel(self.pixel, False, 0.0)
        found, box = self._tracker.update(cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR))
        x, y, w, h = (float(v) for v in box)
        inside = found and x >= 0 and y >= 0 and x + w <= self.width and y + h <= self.height
        clipped = _box_around((x + w / 2, y + h / 2), int(round(w)), self.width, self.height)
        patch = _gray_patch(rgb, clipped)
        similarity = _similarity(patch, self._patch) if inside else 0.0
        if not inside or similarity < self.min_similarity:
            self.tracking = False  # the pixel stays where the target was last seen
            return TrackedPixel(self.pixel, False, similarity)
        self._patch, self.pixel = patch, (x + w / 2, y + h / 2)
        return TrackedPixel(self.pixel, True, similarity)


def draw_cross(rgb: np.ndarray, pixel, size: int = 3, colour=RED, thickness: int = 1) -> np.ndarray:
    """A copy of ``rgb`` with a cross of arm ``size`` pixels painted at ``pixel`` ("pixel drawn")."""
    out = np.ascontiguousarray(rgb).copy()
    u, v = int(round(pixel[0])), int(round(pixel[1]))
    cv2.line(out, (u - size, v), (u + size, v), colour, thickness)
    cv2.line(out, (u, v - size), (u, v + size), colour, thickness)
    return out


def normalised_pixel(pixel, width: int, height: int) -> np.ndarray:
    """The pixel as float32 coordinates in [-1, 1] (pixel centres), ("pixel coordinates")."""
    u, v = float(pixel[0]), float(pixel[1])
    return np.array([2.0 * u / width - 1.0, 2.0 * v / height - 1.0], np.float32)


def distance_map(height: int, width: int, pixel, alpha: float) -> np.ndarray:
    """Eq. 7.9: I(i, j) = exp(-alpha * sqrt((i - i0)^2 + (j - j0)^2)), float32 (H, W) in (0, 1].

    Distances are in pixels of this image (the thesis's images are square; these need not
    be), so ``alpha`` is per pixel: the map falls to 1/e at 1/alpha pixels from the target.
    """
    if alpha <= 0:
        raise ValueError(f"alpha must be positive, got {alpha}")
    rows, cols = np.mgrid[0:height, 0:width].astype(np.float32)
    dist = np.sqrt((rows - float(pixel[1])) ** 2 + (cols - float(pixel[0])) ** 2)
    return np.exp(-float(alpha) * dist).astype(np.float32)


def with_distance_channel(rgb: np.ndarray, pixel, alpha: float) -> np.ndarray:
    """The RGB image with the distance map as a fourth uint8 channel, (H, W, 4)."""
    height, width = rgb.shape[:2]
    channel = np.round(distance_map(height, width, pixel, alpha) * 255.0).astype(np.uint8)
    return np.concatenate([rgb, channel[:, :, None]], axis=2)
