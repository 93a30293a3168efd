"""Chapter-6 data: spirals, their shards, augmentation, the expert demo file, the detection set."""

import math

import h5py
import numpy as np
import pytest

from reap.ch6.data import (
    augment_images,
    check_spiral_shard,
    generate_spiral_shard,
    load_expert_demo,
    load_spiral_pairs,
    read_detection_dataset,
    read_spiral_shards,
    save_expert_demo,
    write_detection_dataset,
)
from reap.ch6.env import GantryPickEnv
from reap.ch6.expert import record_expert_demo
from reap.ch6.spiral import (
    PAIRS_PER_SPIRAL,
    SpiralConfig,
    collect_spiral,
    recording_stride,
    sample_spiral,
    spiral_offsets,
)
from reap.core.hdf5 import DatasetError
from reap.core.seeding import episode_rng

# A short spiral, so that the physics of a test recording stays cheap.
SHORT = SpiralConfig(height=0.05, radius_range=(0.01, 0.02), slope_range=(0.02, 0.03))


def test_paper_profile_is_17_spirals_of_981_pairs():
    assert PAIRS_PER_SPIRAL == 981 and round(16680 / 17) == 981


def test_spiral_parameters_stay_in_their_ranges():
    config = SpiralConfig()
    for i in range(200):
        spiral = sample_spiral(episode_rng(1, i), config)
        assert config.radius_range[0] <= spiral.radius <= config.radius_range[1]
        assert config.slope_range[0] <= spiral.slope <= config.slope_range[1]
        assert spiral.direction in (-1, 1) and spiral.turns == pytest.approx(spiral.height / spiral.slope)


def test_spiral_is_a_cone_from_the_grasp_point():
    spiral = sample_spiral(episode_rng(2, 0))
    offsets = spiral_offsets(spiral, 981)
    np.testing.assert_allclose(offsets[0], 0.0, atol=1e-12)  # starts at the grasp pose
    assert offsets[-1, 2] == pytest.approx(spiral.height)
    radius = np.hypot(offsets[:, 0], offsets[:, 1])
    np.testing.assert_allclose(radius, spiral.radius * offsets[:, 2] / spiral.height, atol=1e-12)  # on the cone
    assert np.all(np.diff(offsets[:, 2]) > 0)  # always climbing
    angle = np.unwrap(np.arctan2(offsets[1:, 1], offsets[1:, 0]))
    assert abs(angle[-1] - angle[0]) / (2 * math.pi) == pytest.approx(spiral.turns, rel=0.01)
    rise_per_turn = spiral.height / (abs(angle[-1] - angle[0]) / (2 * math.pi))
    assert rise_per_turn == pytest.approx(spiral.slope, rel=0.01)


def test_a_deep_spiral_starts_below_the_grasp_point_on_the_same_cone():
    params = sample_spiral(episode_rng(2, 0), SpiralConfig(depth=0.006))
    offsets = spiral_offsets(params, 981)
    np.testing.assert_allclose(offsets[0], [0.0, 0.0, -0.006], atol=1e-12)  # straight under the grasp point
    assert offsets[-1, 2] == pytest.approx(params.height)
    radius = np.hypot(offsets[:, 0], offsets[:, 1])
    np.testing.assert_allclose(radius, params.radius * (offsets[:, 2] + 0.006) / (params.height + 0.006), atol=1e-12)
    assert params.turns == pytest.approx((params.height + 0.006) / params.slope)
    below = offsets[:, 2] < 0
    assert 0 < below.sum() < len(offsets) // 10  # a few percent of the pairs look up at the grasp point


def test_a_short_recording_is_slowed_down_to_the_gantry_speed():
    spiral = sample_spiral(episode_rng(2, 0))
    assert recording_stride(spiral, 981, 15, 0.06) == 1
    slow = recording_stride(spiral, 50, 15, 0.06)
    assert slow > 1
    steps = spiral_offsets(spiral, 49 * slow + 1)
    assert np.abs(np.diff(steps, axis=0)).max() * 15 <= 0.06


@pytest.fixture(scope="module")
def spiral():
    return collect_spiral(11, 40, index=2, spiral_config=SHORT)


def test_spiral_records_images_z_and_relative_targets(spiral):
    n = 40
    assert spiral["obs"]["rgb"].shape == (n, 56, 84, 3) and spiral["obs"]["rgb"].dtype == np.uint8
    assert spiral["obs"]["z"].shape == (n,) and spiral["targets"].shape == (n, 3)
    np.testing.assert_allclose(spiral["targets"][0], 0.0, atol=5e-4)  # the first pair is at the grasp pose
    # Target + TCP is the grasp point, fixed while the fingers leave the rooted target alone.
    grasp = spiral["targets"] + spiral["tcp"]
    assert np.ptp(grasp, axis=0).max() < 5e-4
    np.testing.assert_allclose(spiral["obs"]["z"], spiral["tcp"][:, 2], atol=1e-6)
    # The gripper is where the spiral says (to servo precision), so -target follows the cone.
    offsets = spiral_offsets(sample_spiral(episode_rng(11, 2).spawn(2)[1], SHORT), n)
    np.testing.assert_allclose(-spiral["targets"], offsets, atol=2e-3)
    assert len({img.tobytes() for img in spiral["obs"]["rgb"]}) > n // 2  # the view changes


def test_spiral_shard_is_deterministic_and_checked(tmp_path):
    a, b = tmp_path / "a.hdf5", tmp_path / "b.hdf5"
    for path in (a, b):
        summary = generate_spiral_shard(path, 4, [0, 3], 25, spiral_config=SHORT)
        assert summary["samples"] == 50
    check_spiral_shard(a)
    first, second = read_spiral_shards([a]), read_spiral_shards([b])
    assert [s["attrs"]["spiral_index"] for s in first] == [0, 3]
    for x, y in zip(first, second):
        np.testing.assert_array_equal(x["obs"]["rgb"], y["obs"]["rgb"])
        np.testing.assert_array_equal(x["targets"], y["targets"])
        np.testing.assert_array_equal(x["obs"]["z"], y["obs"]["z"])
    pairs = load_spiral_pairs([a])
    assert pairs["rgb"].shape == (50, 56, 84, 3) and pairs["z"].shape == (50,) and pairs["targets"].shape == (50, 3)
    assert list(np.unique(pairs["spiral"])) == [0, 1] and pairs["step"][25] == 0
    with h5py.File(b, "a") as handle:
        del handle["data/demo_1/targets"]
    with pytest.raises(DatasetError, match="targets"):
        check_spiral_shard(b)


def test_augmentation_is_seeded_bounded_and_per_image():
    images = np.random.default_rng(0).integers(0, 256, size=(6, 56, 84, 3), dtype=np.uint8)
    a = augment_images(images, np.random.default_rng(3))
    b = augment_images(images, np.random.default_rng(3))
    np.testing.assert_array_equal(a, b)
    assert a.dtype == np.float32 and a.shape == images.shape and a.min() >= 0.0 and a.max() <= 1.0
    assert not np.array_equal(a, augment_images(images, np.random.default_rng(4)))
    plain = augment_images(images, np.random.default_rng(3), brightness=0.0, contrast=0.0, noise_std=0.0)
    np.testing.assert_allclose(plain, images / 255.0, atol=1e-6)
    bright = augment_images(np.full((2, 4, 4, 3), 0.5, np.float32), np.random.default_rng(1), noise_std=0.0)
    assert bright[0].std() == pytest.approx(0.0, abs=1e-7) and bright[0, 0, 0, 0] != bright[1, 0, 0, 0]


def test_expert_demo_is_cut_where_the_manipulation_begins(tmp_path):
    env = GantryPickEnv()
    try:
        demo = record_expert_demo(4, n_mushrooms=3, env=env)
    finally:
        env.close()
    segment = demo["segment"]
    assert demo["success"]
    assert segment.cut_index == demo["servo_steps"] and list(demo["phase"][segment.cut_index :][:1]) == ["grasp"]
    turn = segment.yaw_change_index
    assert demo["phase"][turn] == "twist" and np.all(np.diff(demo["yaw"][: turn + 1]) < 1e-3)
    assert abs(demo["yaw"][turn + 1] - demo["yaw"][turn]) > 1e-3  # the yaw starts changing at the thesis's cut
    assert np.all(segment.actions[: turn - segment.cut_index, :4] == 0)  # the grasp holds still
    assert np.linalg.norm(demo["targets"][demo["servo_steps"]]) < 1e-3  # servoing ended within delta
    path = tmp_path / "demo.hdf5"
    save_expert_demo(path, demo)
    loaded = load_expert_demo(path)
    np.testing.assert_array_equal(loaded["obs"]["rgb"], demo["obs"]["rgb"])
    np.testing.assert_array_equal(loaded["segment"].actions, segment.actions)
    assert loaded["segment"].cut_index == segment.cut_index and list(loaded["phase"]) == list(demo["phase"])


def test_detection_set_labels_every_visible_cap(tmp_path):
    path = tmp_path / "det.hdf5"
    info = write_detection_dataset(path, seed=2, n_images=6)
    data = read_detection_dataset(path)
    assert data["images"].shape == (6, 56, 84, 3) and info["n_boxes"] == len(data["boxes"]) > 6
    boxes = data["boxes"]
    assert np.all(boxes[:, 0] < boxes[:, 2]) and np.all(boxes[:, 1] < boxes[:, 3])
    assert boxes[:, [0, 2]].min() >= 0 and boxes[:, [0, 2]].max() <= 84 and boxes[:, 3].max() <= 56
    assert data["box_target"].sum() >= 5  # the target is in view (but for an odd corner view)
    # The mushrooms are where the boxes are: cap-coloured (bright) inside, and boxes are per image.
    for j, per_image in enumerate(data["boxes_per_image"]):
        x0, y0, x1, y1 = per_image[0].astype(int)
        assert data["images"][j, y0:y1, x0:x1].mean() > data["images"][j].mean()
