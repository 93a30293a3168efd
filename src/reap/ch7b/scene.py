"""Chapter 7b's scenes: several mock-ups in the chapter-5 xArm scene, one of them the target.

The thesis's goal-conditioned task (§7.3, Fig 7.3) is chapter 5's picking task with
several mushroom mock-ups in view; the policy is told which one to pick by a pixel.  The
scene is chapter 5's simulator (``reap.sims.xarm.pick``) given a whole ``TrialLayout``:
the target and its neighbours, each on its own adhesive root, so the neighbours can be
picked too, which is the failure the thesis calls picking the wrong mushroom.

Layout, drawn in this order from the episode's generator: the target's position (in a
square around the scene centre) and yaw, then each neighbour's mock-up, position (a
distance band and any bearing from the target, kept apart from the others by
``min_spacing``) and yaw, then the gripper's start (in chapter 5's start square, centred
on the mock-ups' centroid, not on the target, so that the nearest mock-up to the image
centre is not a give-away), then the light.  Mock-ups are drawn from chapter 5's
training mock-ups (1-4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from reap.sims.xarm.mockups import TRAIN_MOCKUPS
from reap.sims.xarm.pick import PlacedMockup, TrialLayout, XArmPickConfig

MISSED, PICKED, WRONG = "missed", "picked", "wrong mushroom"


@dataclass(frozen=True)
class GoalSceneConfig:
    mockups: int = 3  # in the scene, the target included
    target_square: float = 0.04  # m, side of the square around the scene centre the target stands in
    neighbour_distance: tuple[float, float] = (0.075, 0.10)  # m, from the target
    min_spacing: float = 0.075  # m between any two stems: the open pads pass between caps
    max_draws: int = 100  # per neighbour, before the layout is declared impossible

    def __post_init__(self) -> None:
        if self.mockups < 1:
            raise ValueError(f"a scene needs at least one mock-up, got {self.mockups}")
        if self.min_spacing > self.neighbour_distance[1]:
            raise ValueError("min_spacing exceeds the largest neighbour distance: no neighbour can be placed")


def sample_goal_layout(config: XArmPickConfig, scene: GoalSceneConfig, rng: np.random.Generator) -> TrialLayout:
    """One scene: the target (the layout's ``mockup_id``) and ``scene.mockups - 1`` neighbours."""
    ids = sorted(TRAIN_MOCKUPS)
    centre = np.asarray(config.mockup_xy, float)
    target_id = int(ids[rng.integers(len(ids))])
    target_xy = centre + rng.uniform(-scene.target_square / 2, scene.target_square / 2, size=2)
    target_yaw = float(rng.uniform(-math.pi, math.pi))
    stems = [target_xy]
    neighbours = []
    for _ in range(scene.mockups - 1):
        mockup_id = int(ids[rng.integers(len(ids))])
        for _draw in range(scene.max_draws):
            bearing = rng.uniform(-math.pi, math.pi)
            distance = rng.uniform(*scene.neighbour_distance)
            xy = target_xy + distance * np.array([math.cos(bearing), math.sin(bearing)])
            if min(np.linalg.norm(xy - s) for s in stems) >= scene.min_spacing:
                break
        else:
            raise ValueError(f"could not place {scene.mockups} mock-ups {scene.min_spacing} m apart")
        stems.append(xy)
        neighbours.append(PlacedMockup(mockup_id, (float(xy[0]), float(xy[1])), float(rng.uniform(-math.pi, math.pi))))
    centroid = np.mean(stems, axis=0)
    half = config.start_square / 2
    start_xy = centroid + rng.uniform(-half, half, size=2)
    direction, colour, ambient, diffuse = config.light.sample(rng, config.random_light)
    return TrialLayout(
        mockup_id=target_id,
        mockup_yaw=target_yaw,
        start_pos=np.array([start_xy[0], start_xy[1], config.start_height]),
        start_yaw=0.0,
        light_direction=direction,
        light_colour=colour,
        ambient=ambient,
        diffuse=diffuse,
        target_xy=(float(target_xy[0]), float(target_xy[1])),
        neighbours=tuple(neighbours),
    )


def goal_outcome(env) -> str:
    """How an episode ended: the target picked, another mock-up picked, or neither."""
    picked = env.picked_mockup()
    return MISSED if picked is None else PICKED if picked == 0 else WRONG
