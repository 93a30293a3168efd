"""The physics that makes chapter 4's task what it is."""

import math

import numpy as np
import pybullet as pb
import pytest

from reap.ch4.env import EnvConfig, MushroomPickEnv
from reap.ch4.expert import ScriptedExpert
from reap.ch4.rollout import run_episode
from reap.core.seeding import episode_rng
from reap.sims.mushroom import MushroomParams, loads_from_deflection, root_stress


def _expert_episode(twist_angle: float, randomisation: str = "partial", index: int = 0, **env_kwargs):
    env = MushroomPickEnv(EnvConfig(randomisation=randomisation, **env_kwargs), render_images=False)
    expert = ScriptedExpert(twist_angle=twist_angle, grasp_force=env.config.finger_force_limit)
    episode = run_episode(env, lambda _o, s: expert.act(s), episode_rng(123, index), record_images=False)
    env.close()
    return episode, expert


def test_stiffness_follows_solid_cylinder_formulas():
    p = MushroomParams(stem_radius=0.01, stem_length=0.04, youngs_modulus=0.12e6, poisson_ratio=0.35)
    area, inertia, polar = math.pi * 1e-4, math.pi * 1e-8 / 4, math.pi * 1e-8 / 2
    shear = 0.12e6 / (2 * 1.35)
    assert p.k_axial == pytest.approx(0.12e6 * area / 0.04)
    assert p.k_twist == pytest.approx(shear * polar / 0.04)
    assert p.k_bend == pytest.approx(3 * 0.12e6 * inertia / 0.04)


def test_von_mises_stress_matches_the_thesis_equations():
    p = MushroomParams()
    r, length = p.stem_radius, p.stem_length
    area, inertia, polar = math.pi * r**2, math.pi * r**4 / 4, math.pi * r**4 / 2
    axial, bend_force, torque = 1.3, 0.02, 0.004
    sigma = axial / area + bend_force * length * r / inertia
    tau = torque * r / polar
    assert root_stress(p, axial, bend_force, torque) == pytest.approx(math.sqrt(sigma**2 + 3 * tau**2))
    loads = loads_from_deflection(p, stretch=0.002, bend_angle=0.1, twist_angle=0.5)
    assert loads.axial_force == pytest.approx(p.k_axial * 0.002)
    assert loads.twist_torque == pytest.approx(p.k_twist * 0.5)
    expected = root_stress(p, p.k_axial * 0.002, p.k_bend * 0.1 / length, p.k_twist * 0.5)
    assert loads.sigma_vm == pytest.approx(expected)


def test_yield_calibration_pull_alone_exceeds_what_a_1N_grip_can_hold():
    """Pure pull to yield needs S_y * A; two fingers at 1 N with friction 1 hold 2 N."""
    p = MushroomParams()
    pull_to_yield = p.yield_stress * p.area + p.mass * 9.81
    grip_capacity = 2 * 1.0 * (p.friction * 1.0)  # two contacts, mu_cap * mu_finger, 1 N each
    assert pull_to_yield > grip_capacity
    # ...while twisting by the expert's quarter turn alone exceeds yield at nominal material.
    assert loads_from_deflection(p, 0.0, 0.0, math.pi / 2).sigma_vm > p.yield_stress


def test_a_steady_pull_on_the_cap_gives_the_stress_of_the_formula():
    """Pull the cap up with a known force in the simulation: sigma = (F - m g) / A."""
    env = MushroomPickEnv(EnvConfig(), render_images=False)
    env.reset(options={"rng": episode_rng(0, 0)})
    p, client = env.mushroom_params, env._client
    pull = 1.5  # N: below the 2.5 N that would outroot it
    for _ in range(2000):  # ~2 s at 960 Hz: the critically damped spring settles
        client.applyExternalForce(env.mushroom, 1, [0, 0, pull], [0, 0, 0], pb.LINK_FRAME)
        env._apply_root_spring()
        client.stepSimulation()
    assert env.rooted
    assert env.state()["stress"] == pytest.approx((pull - p.mass * 9.81) / p.area, rel=0.05)
    env.close()


def test_pressing_down_does_not_outroot():
    env = MushroomPickEnv(EnvConfig(), render_images=False)
    env.reset(options={"rng": episode_rng(0, 0)})
    for _ in range(500):
        env._client.applyExternalForce(env.mushroom, 1, [0, 0, -20.0], [0, 0, 0], pb.LINK_FRAME)
        env._apply_root_spring()
        env._client.stepSimulation()
    assert env.rooted and env.state()["stress"] < 1.0
    env.close()


def test_pulling_alone_under_a_1N_squeeze_slips():
    episode, expert = _expert_episode(twist_angle=0.0)
    assert expert.phase == "pull"  # it did grasp and pull
    assert not episode["detached"]
    assert not episode["success"]
    assert episode["peak_stress"] < MushroomParams().yield_stress
    assert episode["obs"]["finger_force"][-1] == 0.0  # the cap has left the fingers
    assert 0.8 < episode["obs"]["finger_force"].max() < 1.3  # after a real ~1 N squeeze


def test_a_stronger_grip_pulls_it_out_without_twisting():
    """The slip is the force limit's doing: at 4 N the same pull outroots."""
    episode, _ = _expert_episode(twist_angle=0.0, finger_force_limit=4.0)
    assert episode["detached"]


def test_twist_then_pull_outroots_and_lifts():
    for index in range(3):
        episode, _ = _expert_episode(twist_angle=math.pi / 2, index=index)
        assert episode["detached"] and episode["success"], f"episode {index}"


def test_twist_then_pull_outroots_under_full_randomisation():
    successes = [_expert_episode(math.pi / 2, "full", index)[0]["success"] for index in range(4)]
    assert all(successes)


def test_observations_have_the_thesis_shapes():
    env = MushroomPickEnv(EnvConfig())
    obs, _ = env.reset(options={"rng": episode_rng(0, 0)})
    assert obs["gray"].shape == (61, 89, 1) and obs["gray"].dtype == np.uint8
    assert obs["depth"].shape == (61, 89, 1) and obs["depth"].dtype == np.uint8
    assert env.action_space.shape == (8,)
    assert obs["gray"].std() > 5  # a real picture, not a blank
    env.close()


def test_same_episode_generator_gives_the_same_episode():
    env = MushroomPickEnv(EnvConfig(randomisation="full"))
    first, _ = env.reset(options={"rng": episode_rng(5, 2)})
    second, _ = env.reset(options={"rng": episode_rng(5, 2)})
    other, _ = env.reset(options={"rng": episode_rng(5, 3)})
    np.testing.assert_array_equal(first["gray"], second["gray"])
    np.testing.assert_array_equal(first["depth"], second["depth"])
    assert not np.array_equal(first["gray"], other["gray"])
    env.close()


def test_partial_randomisation_changes_only_the_gripper_start():
    env = MushroomPickEnv(EnvConfig(randomisation="partial"), render_images=False)
    layouts = []
    for index in range(3):
        env.reset(options={"rng": episode_rng(9, index)})
        layouts.append(env.layout)
    assert all(lay.mushroom == layouts[0].mushroom and lay.camera == layouts[0].camera for lay in layouts)
    assert len({tuple(lay.start_pos.round(6)) for lay in layouts}) == 3
    env.close()


def test_full_randomisation_varies_camera_and_size_within_bounds():
    config = EnvConfig(randomisation="full")
    env = MushroomPickEnv(config, render_images=False)
    nominal = config.mushroom
    for index in range(5):
        env.reset(options={"rng": episode_rng(9, index)})
        lay = env.layout
        assert abs(lay.mushroom.cap_radius / nominal.cap_radius - 1) <= 0.10 + 1e-9
        assert abs(lay.camera.distance_scale - 1) <= 0.05 + 1e-9
        assert abs(lay.camera.principal_dx) <= 0.05 and abs(lay.camera.principal_dy) <= 0.05
        assert lay.camera != config.camera
        assert 0.05e6 <= lay.mushroom.youngs_modulus <= 0.15e6
    env.close()
