"""Chapter 6's training data: conical spirals up from the grasp pose (§6.3).

"The target mushroom is randomly placed ... the gripper is manually moved in a position
that allows for firm grasping ... then moved upwards in a conical spiral with its
position and the corresponding image from the in-hand camera recorded at regular
intervals.  The radius and the slope of the conical spiral are randomized."

The spiral's apex is the grasp point; it climbs to `height` above it while its radius
grows in proportion, to `radius` at the top (so the cone's half-angle is
atan(radius / height)).  Its *slope* is the climb per turn (the pitch of the coil), so
a shallow spiral winds many times round the cone and a steep one few.  Samples are
equally spaced in time at the control rate; the angle and the height grow uniformly,
so the coil is denser near the apex, where the grasp is decided.

Below the grasp pose (`depth`, a deviation from §6.3, 0 in every profile).  The thesis's
spirals start at the grasp pose, so no label ever says "up": a model that ends a descent
a few millimetres low has never seen such a view and keeps predicting "down" (measured
by reap.ch6.diagnose: nearly every closed-loop step below the grasp point says "further
down").  With `depth` > 0 the cone's apex is that far below the grasp point, straight
under it, and the coil passes through the grasp height with a radius of
radius * depth / (height + depth), so the data holds views just below the grasp with
labels that point up.  At 6 mm and 75 pairs a spiral (~3 pairs below the grasp point) it
changed neither that nor the success (README, chapter 6).  The TCP never goes below the
z slide's floor (GantryPickConfig.z_range).

The gripper follows the spiral through the physics (its fingers drift and brush the
neighbours as they would), commanded by the velocity that reaches the next sample in
one control step; when a short recording (few pairs) would need more than the gantry's
speed, the spiral is slowed down and only every `stride`-th step is recorded, so the
trajectory is the same whatever the number of pairs.

Recorded per sample: the image, the z reading and the target position relative to the
gripper (the true grasp point in the gripper frame, from the simulator's geometry).
Paper profile: 17 spirals of ~981 pairs (16,680 in all).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from reap.ch6.env import GantryPickConfig, GantryPickEnv
from reap.core.seeding import episode_rng

PAPER_SPIRALS = 17
PAPER_PAIRS = 16680
PAIRS_PER_SPIRAL = round(PAPER_PAIRS / PAPER_SPIRALS)  # 981


@dataclass(frozen=True)
class SpiralConfig:
    height: float = 0.13  # m above the grasp point; servoing starts 70-110 mm above it
    depth: float = 0.0  # m below the grasp point where the spiral starts (thesis: 0)
    radius_range: tuple[float, float] = (0.01, 0.05)  # m, the cone's radius at the top
    slope_range: tuple[float, float] = (0.012, 0.030)  # m of climb per turn
    speed_margin: float = 0.9  # of the gantry's max speed


@dataclass(frozen=True)
class SpiralParams:
    radius: float
    slope: float  # m per turn
    height: float
    phase: float  # rad, where the first turn starts
    direction: int  # +1 anticlockwise, -1 clockwise (seen from above)
    depth: float = 0.0  # m below the grasp point where it starts

    @property
    def turns(self) -> float:
        return (self.height + self.depth) / self.slope

    def to_dict(self) -> dict:
        return {
            "radius": self.radius,
            "slope": self.slope,
            "height": self.height,
            "phase": self.phase,
            "direction": self.direction,
            "depth": self.depth,
            "turns": self.turns,
        }


def sample_spiral(rng: np.random.Generator, config: SpiralConfig = SpiralConfig()) -> SpiralParams:
    """Radius, slope, starting phase and direction: drawn in this order."""
    radius = rng.uniform(*config.radius_range)
    slope = rng.uniform(*config.slope_range)
    phase = rng.uniform(-math.pi, math.pi)
    direction = 1 if rng.uniform() < 0.5 else -1
    return SpiralParams(float(radius), float(slope), float(config.height), float(phase), direction, float(config.depth))


def spiral_offsets(params: SpiralParams, n: int) -> np.ndarray:
    """(n, 3) TCP offsets from the grasp point, equally spaced in time from apex to top."""
    u = np.linspace(0.0, 1.0, int(n))
    rho = params.radius * u
    angle = params.phase + params.direction * 2 * math.pi * params.turns * u
    z = (params.height + params.depth) * u - params.depth
    return np.stack([rho * np.cos(angle), rho * np.sin(angle), z], axis=1)


def recording_stride(
    params: SpiralParams, n_pairs: int, control_hz: float, max_speed: float, margin: float = 0.9
) -> int:
    """Smallest k such that the spiral, recorded every k control steps, keeps under max speed."""
    fine = spiral_offsets(params, 20000)
    path_velocity = np.abs(np.diff(fine, axis=0)).max(axis=0) * (len(fine) - 1)  # per unit of u, per axis
    # At stride k the spiral lasts (n_pairs - 1) k / control_hz seconds.
    needed = float(path_velocity.max()) * control_hz / ((n_pairs - 1) * margin * max_speed)
    return max(1, math.ceil(needed - 1e-9))


def collect_spiral(
    seed: int,
    n_pairs: int = PAIRS_PER_SPIRAL,
    *,
    index: int = 0,
    config: GantryPickConfig | None = None,
    spiral_config: SpiralConfig = SpiralConfig(),
    n_mushrooms: int | None = None,
    env: GantryPickEnv | None = None,
    render: bool = True,
) -> dict:
    """Record spiral `index` of `seed`: a pure function of (seed, index, n_pairs, configs).

    The episode's generator is split into two streams, the cluster (with drift and light)
    and the spiral, so the same cluster gets the same spiral whatever else changes.
    Returns obs ("rgb" (T, 56, 84, 3) uint8, "z" (T,)), "targets" (T, 3, m), "tcp"
    (T, 3), "actions" (T, 5, the commands that lead to the next sample, stride steps
    each), the spiral's parameters, stride, layout and cluster size.
    """
    if n_pairs < 2:
        raise ValueError("a spiral needs at least two pairs")
    layout_rng, spiral_rng = episode_rng(seed, index).spawn(2)
    spiral = sample_spiral(spiral_rng, spiral_config)
    owned = env is None
    env = env or GantryPickEnv(config, render_images=render)
    was_rendering = env.render_images
    try:
        env.render_images = render
        cfg = env.config
        stride = recording_stride(spiral, n_pairs, cfg.control_hz, cfg.max_speed, spiral_config.speed_margin)
        waypoints = spiral_offsets(spiral, (n_pairs - 1) * stride + 1)
        options = {"rng": layout_rng, "start": waypoints[0] if spiral.depth else "grasp"}
        if n_mushrooms is not None:
            options["n_mushrooms"] = int(n_mushrooms)
        obs, info = env.reset(options=options)
        grasp = env.grasp_point_start
        state = info["state"]
        rgb, z, targets, tcp, actions = [], [], [], [], []
        for i in range(n_pairs):
            rgb.append(obs["rgb"])
            z.append(float(obs["z"][0]))
            targets.append(state["target_rel"])
            tcp.append(state["tcp"])
            if i == n_pairs - 1:
                actions.append(np.zeros(5, np.float32))
                break
            env.render_images = False
            for k in range(stride):
                step = i * stride + k
                # The command that takes the commanded pose to the next waypoint in one step.
                velocity = (grasp + waypoints[step + 1] - env.command[:3]) * cfg.control_hz
                action = np.array([*velocity, 0.0, 0.0], np.float32)
                if k == 0:
                    actions.append(action)
                if k == stride - 1:
                    env.render_images = render
                obs, _, _, _, info = env.step(action)
            state = info["state"]
        out = {
            "obs": {"rgb": np.asarray(rgb, np.uint8), "z": np.asarray(z, np.float32)},
            "targets": np.asarray(targets, np.float32),
            "tcp": np.asarray(tcp, np.float32),
            "actions": np.asarray(actions, np.float32),
            "spiral": spiral.to_dict(),
            "stride": int(stride),
            "control_hz": float(cfg.control_hz),
            "seed": int(seed),
            "index": int(index),
            "layout": env.layout.to_dict(),
            "n_mushrooms": env.layout.n_mushrooms,
        }
    finally:
        env.render_images = was_rendering
        if owned:
            env.close()
    return out
