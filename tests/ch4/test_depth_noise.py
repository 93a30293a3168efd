"""Depth corruption sits on edges and nowhere else."""

import numpy as np

from reap.ch4.env import SOIL_RELIEF_DEPTH, EnvConfig, MushroomPickEnv, noisy_depth, soil_relief_mesh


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


def _clean_depth_turned(yaw: float) -> np.ndarray:
    """Noise-free depth seen from a hand right above the mushroom, turned to `yaw`."""
    env = MushroomPickEnv(EnvConfig(depth_noise_std=0.0, depth_dropout=0.0))
    env.reset(seed=0)
    position = [0.0, 0.0, float(env.hand_pose()[0][2])]
    env._client.resetBasePositionAndOrientation(env.hand, position, env._hand_quat(yaw))
    depth = env._render()[1]
    env.close()
    return depth.astype(np.float32) / 255.0


def test_soil_relief_lets_the_depth_camera_see_a_twist():
    # Turning about the mushroom's axis leaves a flat floor's depth map unchanged (the
    # mushroom is round), so only the soil's relief shows a depth agent its twist.
    mesh = soil_relief_mesh()
    heights = np.asarray(mesh["vertices"])[:, 2]
    assert heights.max() <= 0.0 and heights.min() >= -SOIL_RELIEF_DEPTH - 1e-9
    assert heights.std() > 0.1 * SOIL_RELIEF_DEPTH
    change = np.abs(_clean_depth_turned(0.0) - _clean_depth_turned(np.pi / 2))
    assert np.mean(change > 1.5 / 255.0) > 0.05
