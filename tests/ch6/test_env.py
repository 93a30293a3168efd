"""The chapter-6 analogue's physics: the root needs the twist, the soft fingers drift, clusters."""

import dataclasses
import math

import numpy as np
import pytest

from reap.ch6 import gripper as gg
from reap.ch6.clusters import (
    CH6_MUSHROOM,
    Cluster,
    ClusterConfig,
    MushroomSpec,
    finger_paths,
    grasp_height,
    mushroom_of_size,
    sample_cluster,
)
from reap.ch6.env import IMAGE_HEIGHT, IMAGE_WIDTH, GantryLayout, GantryPickEnv, sample_layout
from reap.ch6.expert import ManipulationScript
from reap.core.seeding import episode_rng


@pytest.fixture(scope="module")
def env():
    environment = GantryPickEnv(render_images=False)
    yield environment
    environment.close()


def _manipulate(env, script: ManipulationScript) -> dict:
    actions, _ = script.actions(env.config.control_hz)
    for action in actions:
        _, _, _, _, info = env.step(action)
    return info["state"]


def _layout(mushrooms, widths=(0.0, 0.0, 0.0), start=(0.0, 0.0, 0.08)) -> GantryLayout:
    cluster = Cluster(tuple(MushroomSpec(xy, mushroom_of_size(radius)) for xy, radius in mushrooms))
    return GantryLayout(
        cluster,
        np.asarray(start, float),
        np.zeros((3, 2)),
        np.asarray(widths, float),
        (0.3, 0.3, 0.9),
        (1.0, 1.0, 1.0),
        0.6,
        0.4,
    )


def test_spaces_and_observation(env):
    obs, info = env.reset(options={"rng": episode_rng(0, 0), "n_mushrooms": 3})
    assert obs["rgb"].shape == (IMAGE_HEIGHT, IMAGE_WIDTH, 3) == (56, 84, 3) and obs["rgb"].dtype == np.uint8
    assert env.observation_space.contains(obs) and env.action_space.shape == (5,)
    state = info["state"]
    assert obs["z"][0] == pytest.approx(state["tcp"][2])  # the z encoder reads the TCP height
    np.testing.assert_allclose(state["target_rel"], -env.layout.start_offset, atol=1e-3)


@pytest.mark.parametrize("index", [0, 1])
def test_twist_then_lift_outroots_and_holds(env, index):
    env.reset(options={"rng": episode_rng(5, index), "n_mushrooms": 3, "start": "grasp"})
    state = _manipulate(env, ManipulationScript())
    assert not state["rooted"] and state["held"] and state["lifted"] >= env.config.lift_height
    assert state["success"]


@pytest.mark.parametrize("index", [0, 1])
def test_pulling_alone_slips_and_leaves_it_rooted(env, index):
    env.reset(options={"rng": episode_rng(5, index), "n_mushrooms": 3, "start": "grasp"})
    peak_grip = 0.0
    actions, phases = ManipulationScript(twist_angle=0.0).actions(env.config.control_hz)
    for action, phase in zip(actions, phases):
        _, _, _, _, info = env.step(action)
        if phase == "grasp":
            peak_grip = max(peak_grip, info["state"]["grip_force"])
    state = info["state"]
    assert peak_grip > 3.0  # a real squeeze (three fingers, <= 2.5 N each)
    assert state["rooted"] and state["peak_stress"] < env.target_params.yield_stress
    assert not state["held"] and not state["success"] and state["lifted"] < 0.002


def test_root_calibration_against_the_soft_gripper():
    """Pulling alone needs more than the fingers hold by friction; the quarter turn yields the stem."""
    gripper = gg.SoftGripperParams()
    for radius in (0.015, 0.025):  # 30 and 50 mm caps
        p = mushroom_of_size(radius)
        pull_capacity = 3 * gripper.max_tip_force * gripper.friction * p.friction
        assert p.yield_stress * p.area > 1.3 * pull_capacity  # the most three fingers can hold
        # Pure torsion yields at theta = S_y l / (sqrt(3) G r), well inside the expert's 90 degrees.
        theta = p.yield_stress * p.stem_length / (math.sqrt(3) * p.shear_modulus * p.stem_radius)
        assert theta < 0.8 * ManipulationScript().twist_angle


def test_a_grasp_too_high_slips(env):
    """z matters: closing 7 mm above the cap's widest circle fails where the right height works."""
    layout = sample_layout(env.config, episode_rng(7, 1), 3)
    outcomes = {}
    for dz in (0.0, 0.007):
        env.reset(options={"layout": layout, "start": np.array([0.0, 0.0, dz])})
        outcomes[dz] = _manipulate(env, ManipulationScript())["success"]
    assert outcomes == {0.0: True, 0.007: False}


def _grasp_from(env, layout, dz: float) -> tuple[dict, float]:
    """Replay the expert's manipulation from dz above the grasp point: (final state, peak soil force)."""
    env.reset(options={"layout": layout, "start": np.array([0.0, 0.0, dz])})
    actions, phases = ManipulationScript().actions(env.config.control_hz)
    soil = 0.0
    for action, phase in zip(actions, phases):
        _, _, _, _, info = env.step(action)
        if phase == "grasp":
            soil = max(soil, sum(p[9] for i in range(gg.FINGER_COUNT) for p in env._finger_contacts(env.soil, i)))
    return info["state"], soil


def test_too_low_the_tips_of_buckling_fingers_land_on_the_casing(env):
    """8 mm too low: on a 30 mm cap (widest circle 12.6 mm up) the fingertips reach the
    casing before they close and the fingers buckle on it, carrying tens of newtons, not
    the z slide's 500 N as straight columns would; a 50 mm cap stands high enough for the
    tips to stay clear, and the fingers wrap it from below its widest circle.  Whether the
    buckled fingers still pick is left to the envelope (`reap.ch6.envelope`): here, with
    no drift and no close neighbour, the twist drags the tips free and they close in time."""
    neighbour = ((0.09, 0.0), 0.02)
    small, large = _layout([((0.0, 0.0), 0.015), neighbour]), _layout([((0.0, 0.0), 0.025), neighbour])
    right, soil_right = _grasp_from(env, small, 0.0)
    assert right["success"] and soil_right == 0.0
    _, soil = _grasp_from(env, small, -0.008)
    assert 5.0 < soil < 150.0
    wrapped, soil_large = _grasp_from(env, large, -0.008)
    assert wrapped["success"] and soil_large == 0.0


def test_a_free_finger_inflates_into_an_arc_and_settles(env):
    """A uniform moment on every bending joint: each bends by M / k_b from rest, and the
    chain (with its armature) comes to rest rather than ringing at the physics rate."""
    env.reset(options={"layout": _layout([((0.0, 0.0), 0.02)], start=(0.0, 0.0, 0.08))})
    for _ in range(30):  # 2 s at full valve, far above the cap
        env.step(np.array([0.0, 0.0, 0.0, 0.0, 1.0]))
    params = env.config.gripper
    states = env._client.getJointStates(env.gantry, [j for joints in gg.BENDING_JOINTS for j in joints])
    angles = np.array([s[0] for s in states]).reshape(gg.FINGER_COUNT, gg.FINGER_SEGMENTS)
    rates = np.array([s[1] for s in states])
    bend = env.pressure * params.curl_torque / params.segment_stiffness
    np.testing.assert_allclose(angles[:, 1:], bend, atol=0.02)  # the bends, from straight
    np.testing.assert_allclose(angles[:, 0] - env._rest[0], bend, atol=0.02)  # the root, from its drifted rest
    assert np.abs(rates).max() < 0.05
    assert 80.0 < params.tip_stiffness() < 120.0  # N/m, a soft finger


def test_hysteresis_depends_on_the_direction_of_the_last_motion(env):
    """A play of width b: after moving +x the tips rest b behind (-x), after moving -x, b ahead."""
    width = 0.003

    def resting_tip_x(widths, direction):
        env.reset(options={"layout": _layout([((0.0, 0.0), 0.02)], widths=widths)})
        for _ in range(15):  # 20 mm at 20 mm/s, then stop and settle
            env.step(np.array([0.02 * direction, 0.0, 0.0, 0.0, 0.0]))
        for _ in range(8):
            env.step(np.zeros(5))
        return env.tip_displacements()[:, 0]

    after_plus = resting_tip_x([width] * 3, +1)
    after_minus = resting_tip_x([width] * 3, -1)
    assert np.all(after_plus < -0.002) and np.all(after_minus > 0.0015)  # beside a ~0.5 mm sag under gravity
    np.testing.assert_allclose(after_minus - after_plus, 2 * width, atol=0.0008)
    no_play = resting_tip_x([0.0] * 3, -1) - resting_tip_x([0.0] * 3, +1)
    np.testing.assert_allclose(no_play, 0.0, atol=0.0005)


def test_a_neighbour_displaces_the_finger_it_touches(env):
    """Finger 0 (+x) is pushed into a neighbour's cap: it deflects by millimetres, the others do not."""
    target, neighbour = ((0.0, 0.0), 0.02), ((0.066, 0.0), 0.02)

    def tips_after_push(mushrooms):
        h = grasp_height(mushroom_of_size(0.02))
        env.reset(options={"layout": _layout(mushrooms, start=(0.0, 0.0, 0.0)), "start": "grasp"})
        assert abs(env.state()["tcp"][2] - h) < 1e-3
        for _ in range(10):  # 10 mm towards the neighbour
            env.step(np.array([0.015, 0.0, 0.0, 0.0, 0.0]))
        for _ in range(4):
            env.step(np.zeros(5))
        return env.tip_displacements(), env.state()["neighbour_contacts"]

    free, free_contacts = tips_after_push([target])
    pushed, contacts = tips_after_push([target, neighbour])
    assert not any(free_contacts) and contacts[0] and not any(contacts[1:])
    assert np.linalg.norm(pushed[0, :2] - free[0, :2]) > 0.003
    assert np.abs(pushed[1:, :2] - free[1:, :2]).max() < 0.001


def test_clusters_have_2_to_5_caps_of_30_to_50_mm_without_overlap():
    config = ClusterConfig()
    for index in range(40):
        n = 2 + index % 4
        cluster = sample_cluster(episode_rng(3, index), n, config)
        assert len(cluster.mushrooms) == n
        centres = [np.asarray(m.xy) for m in cluster.mushrooms]
        radii = [m.params.cap_radius for m in cluster.mushrooms]
        assert all(0.015 <= r <= 0.025 for r in radii)
        for i in range(n):
            for j in range(i + 1, n):
                assert np.linalg.norm(centres[i] - centres[j]) >= radii[i] + radii[j] + config.gap[0] - 1e-9
        # Each neighbour is within a cluster gap of some other mushroom, and off the open fingers' paths.
        for k in range(1, n):
            gaps = [np.linalg.norm(centres[k] - centres[i]) - radii[k] - radii[i] for i in range(n) if i != k]
            assert min(gaps) <= config.gap[1] + 1e-9
            for root, tip in finger_paths(centres[0]):
                t = np.clip((centres[k] - root) @ (tip - root) / ((tip - root) @ (tip - root)), 0, 1)
                assert np.linalg.norm(centres[k] - (root + t * (tip - root))) >= radii[k] + gg.FINGER_RADIUS


def test_layout_is_a_pure_function_of_the_generator(env):
    a = sample_layout(env.config, episode_rng(9, 4))
    b = sample_layout(env.config, episode_rng(9, 4))
    assert a.to_dict() == b.to_dict()
    assert sample_layout(env.config, episode_rng(9, 5)).to_dict() != a.to_dict()
    assert CH6_MUSHROOM.cap_radius == 0.02 and dataclasses.is_dataclass(a)
