"""Chapter-6 mushrooms: their shape, their root, and clusters of 2-5 placed at random.

Shape.  Caps are 30-50 mm across (§6.3).  A cap is a dome: the upper part of an
ellipsoid whose widest circle (the "equator") lies `CAP_EQUATOR` of the cap height
above the cap's base, with the rim curving a little back under it.  The dome matters
for the grasp: fingertips that close above the equator meet a surface that leans
away, so a grasp 5 mm too high is weak and lets the cap slip out as the stem is drawn
from the casing, which is the failure the thesis attributes to z errors (§6.4).

Root.  The target keeps chapter 4's 4-DOF spring root with von Mises failure
(`mushroom_model`).  Its calibration follows chapter 4's rule for this gripper: pulled
alone under the soft gripper's force limit (three fingers, at most 2.5 N each, friction
0.5: at most 3.75 N), the cap slips out of the fingers before the stem yields, while a
quarter-turn twist outroots it.  That needs a stem that is thick and short compared
with chapter 4's (radius 0.4 and length 0.6 of the cap radius: the short visible stem
of a mushroom in the bed) and a yield stress of 45 kPa.  Pulling alone then needs
S_y A = 5.1-14 N; the stem yields in pure torsion after
theta = S_y l / (sqrt(3) G r) = 1.09 rad (63 degrees) at nominal E and nu, whatever the
size (+-10 % with the stem length), so the expert's 90-degree twist suffices, with a
torque 2-6 times below the most the fingers can pass on by friction.  The casing soil
still holds an outrooted stem a little (`GantryPickConfig.casing_force`).
`tests/test_ch6_env.py` checks this in simulation.

Neighbours are rooted too, by pybullet's own joint servo (no per-step cost), so they
lean when a finger pushes them hard (a finger sweeping round in the twist would
otherwise jam against them), but never outroot.

Placement.  The target stands at a random point; each neighbour is put next to an
already placed mushroom (so they form a cluster), at an edge-to-edge gap drawn from
`gap`, and rejected if it overlaps another cap or covers the path of an open finger
at the target's grasp pose, so that a correct grasp is always possible while the
fingers still brush their neighbours on the way down and during a spiral.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from reap.ch6.gripper import (
    FINGER_ANGLES,
    FINGER_RADIUS,
    PALM_RING_RADIUS,
    REST_SPLAY,
    TIP_REACH,
)
from reap.core.io import process_temp_file
from reap.sims.mushroom import MushroomParams

CAP_EQUATOR = 0.3  # widest circle of the cap, as a fraction of its height above its base
_CAP_SEMI_AXIS = 1.0 - CAP_EQUATOR  # ellipsoid semi-axis along the stem (unit cap height 1)

# A chapter-6 mushroom of 40 mm cap diameter; others are this one scaled (see module docstring).
CH6_MUSHROOM = MushroomParams(
    stem_radius=0.008, stem_length=0.012, cap_radius=0.020, cap_height=0.016, yield_stress=45.0e3
)


def cap_profile(zeta: np.ndarray | float) -> np.ndarray:
    """Radius of the unit cap (radius 1 at the equator) at height zeta in [0, 1] above its base."""
    zeta = np.asarray(zeta, float)
    return np.sqrt(np.clip(1.0 - ((zeta - CAP_EQUATOR) / _CAP_SEMI_AXIS) ** 2, 0.0, 1.0))


def _cap_obj(rings: int = 7, segments: int = 20) -> str:
    """OBJ text of the unit cap: a closed, convex, outward-facing triangle mesh."""
    zs = np.linspace(0.0, 1.0, rings + 1)[:-1]
    vertices = [(0.0, 0.0, 0.0)]  # bottom centre
    for z in zs:
        r = float(cap_profile(z))
        for k in range(segments):
            a = 2 * math.pi * k / segments
            vertices.append((r * math.cos(a), r * math.sin(a), float(z)))
    top = len(vertices) + 1  # 1-based index of the apex
    vertices.append((0.0, 0.0, 1.0))
    faces = []

    def ring(j: int, k: int) -> int:
        return 2 + j * segments + (k % segments)

    for k in range(segments):  # bottom disc, facing down
        faces.append((1, ring(0, k + 1), ring(0, k)))
    for j in range(rings - 1):
        for k in range(segments):
            a, b, c, d = ring(j, k), ring(j, k + 1), ring(j + 1, k + 1), ring(j + 1, k)
            faces += [(a, b, c), (a, c, d)]
    for k in range(segments):
        faces.append((ring(rings - 1, k), ring(rings - 1, k + 1), top))
    lines = [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in vertices] + [f"f {a} {b} {c}" for a, b, c in faces]
    return "\n".join(lines) + "\n"


@functools.lru_cache(maxsize=1)
def cap_mesh_path() -> str:
    """Path of the unit cap mesh (written once per process, removed when it exits)."""
    text = _cap_obj()
    return process_temp_file("reap_cap_", ".obj", lambda path: Path(path).write_text(text))


def grasp_height(params: MushroomParams) -> float:
    """Height of the cap's equator above the stem base: where the fingertips should close."""
    return params.stem_length + CAP_EQUATOR * params.cap_height


def mushroom_of_size(
    cap_radius: float, stem_factor: float = 1.0, base: MushroomParams = CH6_MUSHROOM
) -> MushroomParams:
    """The chapter-6 mushroom scaled to `cap_radius`, its stem length times `stem_factor`."""
    scaled = base.scaled(cap_radius / base.cap_radius)
    return dataclasses.replace(scaled, stem_length=scaled.stem_length * stem_factor)


@dataclass(frozen=True)
class ClusterConfig:
    sizes: tuple[int, int] = (2, 5)  # mushrooms per cluster, target included (§6.4)
    cap_diameter: tuple[float, float] = (0.030, 0.050)  # m (§6.3)
    stem_jitter: float = 0.10  # stem length x U(1 - j, 1 + j): caps stand at different heights
    gap: tuple[float, float] = (0.001, 0.012)  # m, edge-to-edge gap to the mushroom a neighbour joins
    finger_clearance: float = 0.002  # m, between a neighbour's cap and an open finger at the grasp pose
    target_region: float = 0.08  # m, the target stands in this square (half-side) around the origin
    max_tries: int = 400
    base: MushroomParams = field(default_factory=lambda: CH6_MUSHROOM)


@dataclass(frozen=True)
class MushroomSpec:
    xy: tuple[float, float]
    params: MushroomParams

    def to_dict(self) -> dict:
        return {
            "xy": [float(v) for v in self.xy],
            "cap_radius": self.params.cap_radius,
            "stem_length": self.params.stem_length,
            "stem_radius": self.params.stem_radius,
            "cap_height": self.params.cap_height,
        }


@dataclass(frozen=True)
class Cluster:
    """Mushrooms of one episode; `mushrooms[0]` is the target."""

    mushrooms: tuple[MushroomSpec, ...]

    @property
    def target(self) -> MushroomSpec:
        return self.mushrooms[0]

    @property
    def neighbours(self) -> tuple[MushroomSpec, ...]:
        return self.mushrooms[1:]

    def to_dict(self) -> dict:
        return {"mushrooms": [m.to_dict() for m in self.mushrooms]}


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = float(np.clip((p - a) @ ab / (ab @ ab), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * ab)))


def finger_paths(target_xy: np.ndarray, yaw: float = 0.0) -> list[tuple[np.ndarray, np.ndarray]]:
    """Horizontal footprint (root, tip) of each open finger with the TCP above `target_xy`."""
    tip_r = PALM_RING_RADIUS + TIP_REACH * math.sin(REST_SPLAY)
    out = []
    for phi in FINGER_ANGLES:
        direction = np.array([math.cos(phi + yaw), math.sin(phi + yaw)])
        out.append((target_xy + PALM_RING_RADIUS * direction, target_xy + tip_r * direction))
    return out


def sample_cluster(rng: np.random.Generator, n_mushrooms: int, config: ClusterConfig = ClusterConfig()) -> Cluster:
    """Target plus n - 1 neighbours, without overlap and off the open fingers' paths.

    Draws, in order: the target's position, size and stem; then per neighbour, tries of
    (anchor, angle, gap) with its size and stem drawn first.  A pure function of `rng`.
    """
    if not config.sizes[0] <= n_mushrooms <= config.sizes[1]:
        raise ValueError(f"n_mushrooms must be in {config.sizes}, got {n_mushrooms}")

    def draw_params() -> MushroomParams:
        radius = rng.uniform(*config.cap_diameter) / 2
        stem = rng.uniform(1 - config.stem_jitter, 1 + config.stem_jitter)
        return mushroom_of_size(radius, stem, config.base)

    target_xy = rng.uniform(-config.target_region, config.target_region, size=2)
    placed = [MushroomSpec((float(target_xy[0]), float(target_xy[1])), draw_params())]
    paths = finger_paths(target_xy)
    for _ in range(n_mushrooms - 1):
        params = draw_params()
        radius = params.cap_radius
        for _try in range(config.max_tries):
            anchor = placed[int(rng.integers(len(placed)))]
            angle = rng.uniform(-math.pi, math.pi)
            gap = rng.uniform(*config.gap)
            dist = anchor.params.cap_radius + radius + gap
            xy = np.asarray(anchor.xy) + dist * np.array([math.cos(angle), math.sin(angle)])
            clear = all(
                np.linalg.norm(xy - np.asarray(m.xy)) >= m.params.cap_radius + radius + config.gap[0] - 1e-9
                for m in placed
            )
            clear = clear and all(
                _segment_distance(xy, root, tip) >= radius + FINGER_RADIUS + config.finger_clearance
                for root, tip in paths
            )
            if clear:
                placed.append(MushroomSpec((float(xy[0]), float(xy[1])), params))
                break
        else:
            raise RuntimeError(f"could not place neighbour {len(placed)} in {config.max_tries} tries")
    return Cluster(tuple(placed))
