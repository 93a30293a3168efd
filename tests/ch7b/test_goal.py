"""Chapter 7b's target pixel: the Boosting tracker on rendered frames, and the three goal modes."""

import math

import numpy as np
import pytest

from reap.ch7b.goal import TargetTracker, distance_map, draw_cross, normalised_pixel, with_distance_channel
from reap.sims.xarm.pick import IMAGE_HEIGHT, IMAGE_WIDTH, XArmPickEnv

# The arm moves sideways and down while turning, so the cap crosses the image and leaves it.
SWEEP = np.array([0.03, 0.02, -0.02, 0.2, 0.0], np.float32)
MARGIN = 8  # pixels: the cap's box (14 px) is wholly in view while the true pixel is this far in


def _sweep(steps: int = 25, seed: int = 3):
    """(frames, true pixels of the cap centre) of one rendered sweep of the chapter-5 scene."""
    env = XArmPickEnv()
    try:
        obs, info = env.reset(options={"rng": np.random.default_rng(seed), "mockup_id": 2})
        frames, truth = [obs["rgb"]], [env.project(info["state"]["cap_centre"])]
        for _ in range(steps):
            obs, _, _, _, info = env.step(SWEEP)
            frames.append(obs["rgb"])
            truth.append(env.project(info["state"]["cap_centre"]))
    finally:
        env.close()
    return frames, np.asarray(truth)


@pytest.fixture(scope="module")
def sweep():
    return _sweep()


def _track(frames, first_pixel):
    tracker = TargetTracker(frames[0], first_pixel)
    return [tracker.update(frame) for frame in frames[1:]]


def _in_view(pixel) -> bool:
    return MARGIN <= pixel[0] < IMAGE_WIDTH - MARGIN and MARGIN <= pixel[1] < IMAGE_HEIGHT - MARGIN


def test_the_tracker_follows_a_moving_cap_within_a_few_pixels(sweep):
    frames, truth = sweep
    assert _in_view(truth[0])
    results = _track(frames, truth[0])
    followed = [(r, t) for r, t in zip(results, truth[1:]) if _in_view(t)]
    assert len(followed) >= 10  # the cap really moves across the image: tens of pixels
    assert np.linalg.norm(truth[len(followed)] - truth[0]) > 20
    for result, true_pixel in followed:
        assert result.tracking
        assert np.linalg.norm(np.subtract(result.pixel, true_pixel)) < 4.0


def test_the_tracker_reports_losing_a_cap_that_leaves_the_image_and_keeps_its_last_pixel(sweep):
    frames, truth = sweep
    results = _track(frames, truth[0])
    gone = [i for i, t in enumerate(truth[1:]) if t[1] > IMAGE_HEIGHT + 2]  # the cap is out of the image
    assert gone, "the sweep should carry the cap out of view"
    assert not results[gone[0]].tracking
    lost = next(i for i, r in enumerate(results) if not r.tracking)
    assert all(not r.tracking and r.pixel == results[lost].pixel for r in results[lost:])


def test_the_track_is_the_same_every_time(sweep):
    frames, truth = sweep
    first, again = _track(frames, truth[0]), _track(frames, truth[0])
    assert [r.pixel for r in first] == [r.pixel for r in again]


def test_a_target_outside_the_image_or_a_non_rgb_frame_is_refused(sweep):
    frames, _ = sweep
    with pytest.raises(ValueError, match="outside"):
        TargetTracker(frames[0], (IMAGE_WIDTH + 1, 10))
    with pytest.raises(ValueError, match="RGB"):
        TargetTracker(frames[0][:, :, 0], (10, 10))


def test_the_distance_map_is_eq_7_9():
    alpha, target = 0.25, (30.0, 20.0)  # u across, v down
    image = distance_map(56, 84, target, alpha)
    assert image.shape == (56, 84) and image.dtype == np.float32
    assert image[20, 30] == pytest.approx(1.0)
    assert image[20, 34] == pytest.approx(math.exp(-1.0), rel=1e-5)  # 1/alpha pixels across
    assert image[23, 34] == pytest.approx(math.exp(-alpha * 5.0), rel=1e-5)  # a 3-4-5 triangle
    assert np.unravel_index(np.argmax(image), image.shape) == (20, 30)
    assert np.all(np.diff(image[20, 30:]) < 0) and np.all(np.diff(image[20, :31]) > 0)
    with pytest.raises(ValueError):
        distance_map(56, 84, target, 0.0)
    rgba = with_distance_channel(np.zeros((56, 84, 3), np.uint8), target, alpha)
    assert rgba.shape == (56, 84, 4) and rgba.dtype == np.uint8 and rgba[20, 30, 3] == 255


def test_the_drawn_cross_and_the_coordinates_mark_the_pixel():
    image = np.full((56, 84, 3), 40, np.uint8)
    drawn = draw_cross(image, (30.4, 20.2))
    assert (image == 40).all()  # the observation itself is left as it was
    assert tuple(drawn[20, 30]) == (255, 0, 0) and tuple(drawn[17, 30]) == (255, 0, 0)
    assert tuple(drawn[20, 27]) == (255, 0, 0) and tuple(drawn[25, 35]) == (40, 40, 40)
    np.testing.assert_allclose(normalised_pixel((0, 0), 84, 56), [-1, -1])
    np.testing.assert_allclose(normalised_pixel((42, 28), 84, 56), [0, 0])
    np.testing.assert_allclose(normalised_pixel((84, 56), 84, 56), [1, 1])
