"""`reap ch7b-probe-repl`: can chapter 7's RepL module localise a small target at all?

Why a probe.  Finding 6 (Table 7.2) says that RepL's slots let a policy relate the target
pixel, given as coordinates after the module, to where things are in the image.  In
chapter 7b's rollouts that is confounded with the imitation loss's signal and the
budget; here the answer is known and supervised directly, so whether the module *can*
localise is told apart in minutes.

The task.  Images of chapter 7b's size (56 x 84): a textured compost-like background and
three or four cap-like discs, one of them the target.  The target is given by a hint
pixel a few pixels off its centre (as a tracker's drifting pixel is), in one of the
thesis's three goal modes, by chapter 7b's own functions (``reap.ch7b.models.goal_frames``):
a red cross drawn at the hint, the hint's coordinates concatenated after the encoder, or
the distance-map channel around it.  The network outputs the target cap's exact centre
and, as a second head, which cap it is (the caps ranked left to right).  Passing the hint
through scores the hint's own error (``hint_px``, ~``hint_radius`` x 2/3); to do better a
network must find the caps in the image and pick the one near the hint.  In the
coordinates mode that is finding 6's mechanism in miniature: RepL's slot coordinates
against ResNet18's pooled features, both followed by the hint.

Variants (``VARIANTS``): chapter 7b's ModifiedDP encoder as the default config builds it,
each of its parts changed one at a time (``reap.core.nn.repl.RePLModule``'s arguments),
and DP's ResNet18 with global average pooling or with spatial-softmax keypoints.  For a
RepL encoder each checkpoint also says where the slots look, on held-out images
(``reap.ch7b.readout.slot_attention_arrays``): the patch marginal on the target's patch
(x uniform), the largest slot share there (x uniform) and the nearest slot's mean
coordinate to the target centre in pixels.

A structural bound worth knowing when reading the shares: a transport plan's row for
patch m sums to a_m and slot n's column to b_n, so slot n can put at most a_m / b_n of
its weight on patch m.  With the marginal near uniform (1/M, M = 96 patches) and three
equal slots (b_n = 1/3) no slot can give the target's patch more than 3x the uniform
share, whatever the costs say.

Determinism.  Scenes come from ``numpy`` generators seeded by (seed, split); each run
starts from ``seed_everything(seed)`` so its numbers do not depend on which runs came
before; evaluation forks the torch RNG.  Everything but ``seconds_per_step`` is a
function of (config, arguments) on one CPU.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from tqdm import tqdm

from reap.ch7b.goal import normalised_pixel
from reap.ch7b.models import build_encoder, goal_frames
from reap.ch7b.readout import slot_attention_arrays
from reap.core.io import atomic_write_text, write_json_atomic
from reap.core.nn.repl import RePLModule
from reap.core.seeding import derived_seed, make_generator, seed_everything
from reap.sims.xarm.pick import IMAGE_HEIGHT, IMAGE_WIDTH

MAX_CAPS = 4
GOAL_MODES = ("coords", "drawn", "map")
_TRAIN_TAG, _HELDOUT_TAG, _ORDER_TAG = 1, 2, 3

# name -> (what it is, how it changes chapter 7b's ModifiedDP encoder; None: a ResNet18 encoder).
VARIANTS: dict[str, tuple[str, dict | None]] = {
    "repl": ("RepL as chapter 7b builds it (ModifiedDP's encoder)", {}),
    "repl-uniform-slots": ("RepL, slot marginal b uniform", {"uniform_slot_marginal": True}),
    "repl-uniform-patches": ("RepL, patch marginal a uniform", {"uniform_patch_marginal": True}),
    "repl-no-mesh": ("RepL without MESH (Sinkhorn only)", {"mesh_steps": 0}),
    "repl-mesh-12": ("RepL, 12 MESH steps", {"mesh_steps": 12}),
    "repl-sinkhorn-20": ("RepL, 20 Sinkhorn iterations", {"sinkhorn_iters": 20}),
    "repl-slots-8": ("RepL, 8 slots", {"slots": 8}),
    "repl-deep": ("RepL, eq. 7.8 averages the deep features z_L", {"slot_features": "deep"}),
    "repl-no-coordinates": ("RepL, no patch coordinates in eq. 7.8", {"slot_coordinates": False}),
    "resnet18-average": ("ResNet18, global average pooling (DP's encoder)", None),
    "resnet18-keypoints": ("ResNet18, spatial-softmax keypoints", None),
}
# The default runs, about 14 CPU-minutes at 1,000 steps on 2 shared cores: the chapter's module
# and the best ResNet18 encoder (spatial-softmax keypoints), with the coordinates (finding 6's
# mode) and with the pixel drawn.  The other variants run by name (--runs ...).
DEFAULT_RUNS = ("repl:coords", "resnet18-keypoints:coords", "repl:drawn", "resnet18-keypoints:drawn")


@dataclass(frozen=True)
class SceneConfig:
    """How the probe's images are drawn (pixels unless said)."""

    height: int = IMAGE_HEIGHT
    width: int = IMAGE_WIDTH
    caps: tuple[int, int] = (3, 4)  # the target and two or three distractors
    radius: tuple[float, float] = (4.5, 6.5)
    hint_radius: float = 4.0  # the hint lies uniformly within this distance of the target's centre


@dataclass
class Scenes:
    """A batch of probe scenes: uint8 images (B, H, W, 3), the hint pixel (B, 2), the target's
    centre (B, 2) in pixels, the target's rank among the caps left to right (B,), every cap's
    centre (B, MAX_CAPS, 2) with NaN rows past the scene's caps."""

    rgb: np.ndarray
    hint: np.ndarray
    centre: np.ndarray
    rank: np.ndarray
    caps: np.ndarray


def _background(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    """Compost-like texture: a brown base, a smooth low-frequency field and grain."""
    base = np.array([92.0, 68.0, 48.0]) * rng.uniform(0.8, 1.2)
    coarse = cv2.resize(rng.normal(0.0, 1.0, (h // 7 + 1, w // 7 + 1)).astype(np.float32), (w, h))
    grain = rng.normal(0.0, 1.0, (h, w, 3))
    return base + 18.0 * coarse[..., None] + 10.0 * grain


def _cap_centres(rng: np.random.Generator, n: int, cfg: SceneConfig) -> np.ndarray:
    """``n`` non-overlapping centres inside the image (rejection sampling)."""
    margin = cfg.radius[1] + 1.0
    spacing = 2 * cfg.radius[1] + 3.0
    while True:
        xy = np.column_stack([rng.uniform(margin, cfg.width - margin, n), rng.uniform(margin, cfg.height - margin, n)])
        d = np.linalg.norm(xy[:, None] - xy[None], axis=-1) + np.eye(n) * 1e9
        if d.min() >= spacing:
            return xy


def draw_scene(rng: np.random.Generator, cfg: SceneConfig = SceneConfig()):
    """One scene: (rgb (H, W, 3) uint8, hint (2,), target centre (2,), target rank, caps (n, 2))."""
    n = int(rng.integers(cfg.caps[0], cfg.caps[1] + 1))
    radii = rng.uniform(*cfg.radius, n)
    xy = _cap_centres(rng, n, cfg)
    image = _background(rng, cfg.height, cfg.width)
    ys, xs = np.mgrid[0 : cfg.height, 0 : cfg.width] + 0.5
    for (cx, cy), r in zip(xy, radii, strict=True):
        d = np.hypot(xs - cx, ys - cy)
        cover = np.clip(r - d + 0.5, 0.0, 1.0)[..., None]  # anti-aliased rim
        colour = np.array([222.0, 206.0, 184.0]) + rng.normal(0.0, 10.0, 3)
        shade = (1.0 - 0.35 * np.clip(d / r, 0.0, 1.0) ** 2)[..., None]  # a domed cap
        image = image * (1 - cover) + colour * shade * cover
    target = int(rng.integers(n))
    angle, dist = rng.uniform(0, 2 * np.pi), cfg.hint_radius * np.sqrt(rng.uniform())
    hint = xy[target] + dist * np.array([np.cos(angle), np.sin(angle)])
    hint = np.clip(hint, 0.0, [cfg.width - 1e-3, cfg.height - 1e-3])
    rank = int(np.argsort(np.argsort(xy[:, 0]))[target])
    return np.clip(image, 0, 255).astype(np.uint8), hint, xy[target], rank, xy


def draw_scenes(count: int, seed: int, cfg: SceneConfig = SceneConfig()) -> Scenes:
    rng = np.random.default_rng(seed)
    rgb, hint, centre, rank = [], [], [], []
    caps = np.full((count, MAX_CAPS, 2), np.nan)
    for i in range(count):
        image, h, c, r, xy = draw_scene(rng, cfg)
        rgb.append(image)
        hint.append(h)
        centre.append(c)
        rank.append(r)
        caps[i, : len(xy)] = xy
    return Scenes(np.stack(rgb), np.array(hint), np.array(centre), np.array(rank), caps)


def _normalised(pixels: np.ndarray, cfg: SceneConfig) -> np.ndarray:
    return np.stack([normalised_pixel(p, cfg.width, cfg.height) for p in pixels]).astype(np.float32)


def _pixels(normalised: np.ndarray, cfg: SceneConfig) -> np.ndarray:
    """Inverse of ``normalised_pixel``: [-1, 1] -> pixels (u across, v down)."""
    return (np.asarray(normalised) + 1.0) / 2.0 * np.array([cfg.width, cfg.height])


def variant_encoder_spec(variant: str, base_repl: dict) -> dict:
    """The encoder spec of ``variant``: ModifiedDP's (``base_repl``) with the variant's change,
    or DP's ResNet18 (its width) with average or spatial-softmax pooling."""
    if variant not in VARIANTS:
        raise ValueError(f"unknown probe variant {variant!r}; one of {', '.join(VARIANTS)}")
    change = VARIANTS[variant][1]
    if change is not None:
        return {**base_repl, **change}
    pool = "spatial_softmax" if variant == "resnet18-keypoints" else "average"
    width = base_repl.get("resnet_width", 64)
    return {"type": "resnet18", "norm": base_repl.get("resnet_norm", "batch"), "width": width, "pool": pool}


class ProbeNet(nn.Module):
    """Encoder (+ the hint's coordinates in the "coords" mode) -> MLP -> target centre (2) and
    which cap (MAX_CAPS logits)."""

    def __init__(self, encoder_spec: dict, mode: str, cfg: SceneConfig, hidden: int = 256):
        super().__init__()
        self.mode = mode
        channels = 4 if mode == "map" else 3
        self.encoder = build_encoder(encoder_spec, (cfg.height, cfg.width), channels)
        in_dim = self.encoder.out_features + (2 if mode == "coords" else 0)
        self.head = nn.Sequential(
            nn.Linear(in_dim, hidden), nn.GELU(), nn.Linear(hidden, hidden), nn.GELU(), nn.Linear(hidden, 2 + MAX_CAPS)
        )

    def forward(self, images: torch.Tensor, hint: torch.Tensor):
        features = [self.encoder(images)]
        if self.mode == "coords":
            features.append(hint)
        out = self.head(torch.cat(features, dim=-1))
        return out[:, :2], out[:, 2:]


class ProbeData:
    """Scenes as the network sees them in one goal mode: frames (B, C, H, W) in [0, 1], the
    normalised hint and centre, the rank."""

    def __init__(self, scenes: Scenes, mode: str, cfg: SceneConfig, goal: dict):
        spec = {"goal": {**goal, "mode": mode}}
        frames = goal_frames(scenes.rgb, scenes.hint, spec)
        self.images = torch.from_numpy(np.ascontiguousarray(frames)).permute(0, 3, 1, 2).contiguous()
        self.hint = torch.from_numpy(_normalised(scenes.hint, cfg))
        self.centre = torch.from_numpy(_normalised(scenes.centre, cfg))
        self.rank = torch.from_numpy(scenes.rank.astype(np.int64))

    def __len__(self) -> int:
        return len(self.rank)

    def batch(self, rows):
        return self.images[rows].float().div(255.0), self.hint[rows], self.centre[rows], self.rank[rows]


def _errors_px(predicted: np.ndarray, truth: np.ndarray, cfg: SceneConfig) -> np.ndarray:
    return np.linalg.norm(_pixels(predicted, cfg) - _pixels(truth, cfg), axis=-1)


@torch.no_grad()
def measure(net: ProbeNet, data: ProbeData, cfg: SceneConfig, batch: int = 64) -> dict:
    """Held-out localisation error (pixels), which-cap accuracy and, for RepL, where the slots look."""
    net.eval()
    predicted, correct, marginal, share, nearest = [], [], [], [], []
    for i in range(0, len(data), batch):
        rows = torch.arange(i, min(i + batch, len(data)))
        images, hint, centre, rank = data.batch(rows)
        xy, logits = net(images, hint)
        predicted.append(xy.numpy())
        correct.append((logits.argmax(-1) == rank).numpy())
        if isinstance(net.encoder, RePLModule):
            m, s, slot_xy = slot_attention_arrays(net.encoder, images, centre)
            marginal.append(m)
            share.append(s)
            truth = _pixels(centre.numpy(), cfg)[:, None]
            nearest.append(np.linalg.norm(_pixels(slot_xy, cfg) - truth, axis=-1).min(axis=1))
    errors = _errors_px(np.concatenate(predicted), data.centre.numpy(), cfg)
    out = {"error_px": float(errors.mean()), "error_px_median": float(np.median(errors))}
    out["which_cap_accuracy"] = float(np.concatenate(correct).mean())
    if marginal:
        patches = net.encoder.grid[0] * net.encoder.grid[1]
        shares = np.median(np.concatenate(share), axis=0) * patches
        out["slots"] = {
            "patch_marginal_on_target_vs_uniform": float(np.median(np.concatenate(marginal))),
            "largest_slot_share_on_target_vs_uniform": float(shares.max()),
            "nearest_slot_to_target_px": float(np.median(np.concatenate(nearest))),
        }
    net.train()
    return out


def baselines(data: ProbeData, cfg: SceneConfig) -> dict:
    """What a network that learnt nothing from the image scores: the hint passed through, the
    mean centre; and the which-cap accuracy of always answering the most common rank."""
    centre = data.centre.numpy()
    counts = np.bincount(data.rank.numpy(), minlength=MAX_CAPS)
    return {
        "hint_px": float(_errors_px(data.hint.numpy(), centre, cfg).mean()),
        "mean_centre_px": float(_errors_px(np.broadcast_to(centre.mean(0), centre.shape), centre, cfg).mean()),
        "most_common_cap_accuracy": float(counts.max() / counts.sum()),
    }


def training_step(net: ProbeNet, optimiser, batch, grad_clip: float) -> None:
    """One optimiser step on a batch (images, hint, centre, rank): centre MSE + which-cap CE."""
    images, hint, centre, rank = batch
    xy, logits = net(images, hint)
    loss = F.mse_loss(xy, centre) + F.cross_entropy(logits, rank)
    optimiser.zero_grad(set_to_none=True)
    loss.backward()
    nn.utils.clip_grad_norm_(net.parameters(), float(grad_clip))
    optimiser.step()


def train_run(
    variant: str,
    mode: str,
    train: ProbeData,
    heldout: ProbeData,
    *,
    encoder_spec: dict,
    cfg: SceneConfig,
    steps: Sequence[int],
    seed: int,
    batch_size: int,
    lr: float,
    weight_decay: float,
    grad_clip: float,
    progress: bool = True,
) -> list[dict]:
    """Train one (variant, mode) with direct supervision, measuring at every checkpoint."""
    checkpoints = sorted({int(s) for s in steps})
    seed_everything(seed)
    net = ProbeNet(encoder_spec, mode, cfg)
    if isinstance(net.encoder, RePLModule):
        net.encoder.generator = torch.Generator().manual_seed(derived_seed(seed, 7))
    optimiser = torch.optim.AdamW(net.parameters(), lr=float(lr), weight_decay=float(weight_decay))
    order = make_generator(seed, _ORDER_TAG)
    rows, done, seconds = [], 0, 0.0
    label = f"{variant}:{mode}"
    with tqdm(total=checkpoints[-1], desc=label, unit="step", file=sys.stderr, disable=not progress) as bar:
        for checkpoint in checkpoints:
            t0 = time.perf_counter()
            while done < checkpoint:
                picked = torch.randint(len(train), (int(batch_size),), generator=order)
                training_step(net, optimiser, train.batch(picked), grad_clip)
                done += 1
                bar.update(1)
            seconds += time.perf_counter() - t0
            with torch.random.fork_rng(devices=[]):
                measured = measure(net, heldout, cfg)
            bar.set_postfix(error_px=f"{measured['error_px']:.2f}", which=f"{measured['which_cap_accuracy']:.2f}")
            rows.append(
                {
                    "run": label,
                    "variant": variant,
                    "mode": mode,
                    "steps": checkpoint,
                    **measured,
                    "parameters": int(sum(p.numel() for p in net.parameters())),
                    "seconds_per_step": seconds / checkpoint,
                }
            )
    return rows


def parse_runs(runs: Sequence[str]) -> list[tuple[str, str]]:
    """``variant:mode`` strings -> pairs, checked."""
    pairs = []
    for r in runs:
        variant, _, mode = r.partition(":")
        if variant not in VARIANTS or mode not in GOAL_MODES:
            raise ValueError(
                f"probe run {r!r}: expected <variant>:<mode>, variant one of {', '.join(VARIANTS)}, "
                f"mode one of {', '.join(GOAL_MODES)}"
            )
        pairs.append((variant, mode))
    return pairs


def load_ch7b_settings(config_path: str | Path) -> dict:
    """ModifiedDP's encoder, the goal settings and the optimiser of chapter 7b's config."""
    import yaml

    ch7b = yaml.safe_load(Path(config_path).read_text())["ch7b"]
    train = ch7b["train"]
    return {
        "encoder": dict(ch7b["pipelines"]["ModifiedDP"]["encoder"]),
        "goal": dict(ch7b["goal"]),
        "optimiser": {k: train[k] for k in ("batch_size", "lr", "weight_decay", "grad_clip")},
        "threads": int(train.get("threads", 1)),
    }


def run_probe(
    config_path: str | Path,
    runs: Sequence[str] | None = None,
    *,
    steps: Sequence[int] = (250, 500, 1000),
    seed: int = 0,
    train_scenes: int = 4096,
    heldout_scenes: int = 256,
    scene: SceneConfig = SceneConfig(),
    progress: bool = True,
) -> dict:
    wall, cpu = time.perf_counter(), time.process_time()
    settings = load_ch7b_settings(config_path)
    pairs = parse_runs(DEFAULT_RUNS if runs is None else runs)
    seed_everything(seed, torch_threads=settings["threads"])
    train_scenes_ = draw_scenes(train_scenes, derived_seed(seed, _TRAIN_TAG), scene)
    heldout_scenes_ = draw_scenes(heldout_scenes, derived_seed(seed, _HELDOUT_TAG), scene)
    rows, floors = [], {}
    for mode in dict.fromkeys(m for _, m in pairs):
        train = ProbeData(train_scenes_, mode, scene, settings["goal"])
        heldout = ProbeData(heldout_scenes_, mode, scene, settings["goal"])
        floors = baselines(heldout, scene)
        for variant in (v for v, m in pairs if m == mode):
            spec = variant_encoder_spec(variant, settings["encoder"])
            rows += train_run(
                variant, mode, train, heldout, encoder_spec=spec, cfg=scene, steps=steps, seed=seed,
                progress=progress, **settings["optimiser"],
            )  # fmt: skip
    return {
        "config": str(config_path),
        "seed": seed,
        "steps": sorted({int(s) for s in steps}),
        "scenes": {"train": train_scenes, "heldout": heldout_scenes, **scene.__dict__},
        "modified_dp_encoder": settings["encoder"],
        "optimiser": settings["optimiser"],
        "baselines": floors,
        "variants": {v: VARIANTS[v][0] for v, _ in pairs},
        "rows": rows,
        "timing": {"wall_seconds": time.perf_counter() - wall, "cpu_seconds": time.process_time() - cpu},
    }


def markdown_table(result: dict) -> str:
    b = result["baselines"]
    lines = [
        (
            "| variant | goal | steps | error (px) | which cap | patch marginal on target (x uniform) "
            "| largest slot share on target (x uniform) | nearest slot (px) | s / step |"
        ),
        "|---|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in result["rows"]:
        s = r.get("slots")
        slot_cells = (
            f"{s['patch_marginal_on_target_vs_uniform']:.2f} | {s['largest_slot_share_on_target_vs_uniform']:.2f} "
            f"| {s['nearest_slot_to_target_px']:.1f}"
            if s
            else "- | - | -"
        )
        lines.append(
            f"| {result['variants'][r['variant']]} | {r['mode']} | {r['steps']:,} | {r['error_px']:.2f} "
            f"| {r['which_cap_accuracy']:.2f} | {slot_cells} | {r['seconds_per_step']:.3f} |"
        )
    lines += [
        "",
        (
            f"Floors on the held-out scenes: the hint passed through {b['hint_px']:.2f} px, the mean centre "
            f"{b['mean_centre_px']:.2f} px, the most common cap {b['most_common_cap_accuracy']:.2f}."
        ),
    ]
    return "\n".join(lines) + "\n"


def write_probe(out: str | Path, out_md: str | Path | None, **kw) -> dict:
    result = run_probe(**kw)
    write_json_atomic(out, result)
    if out_md:
        atomic_write_text(out_md, markdown_table(result))
    return result
