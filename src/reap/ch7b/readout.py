"""Does a trained chapter-7b encoder know where the target is?  A linear readout.

A goal-conditioned pipeline can only pick the target if the features its head is given
determine where the target is.  This module measures that directly: the current frame's
embedding (what ``Ch7bPolicy.embed`` hands the head, the goal mode's input included) is
regressed onto the tracked target pixel and onto the recorded action with a ridge
regression (scikit-learn's ``RidgeCV`` on standardised features), fitted on the training
demonstrations' windows and scored by R^2 on the held-out demonstrations' windows, the
same split the training made.  R^2 near 1: the target's position is a linear function of
the features; near 0 or below: the head is not told where the target is, whatever it is
trained on.  The pixel of a "coords" pipeline is part of its features, so its readout is
near 1 wherever there are windows enough to fit it (1.00 at the default profile; the smoke
profile's one training demonstration is too few); the figure is informative for "drawn"
and "map".

For a RepL encoder (ModifiedDP) the readout also says whether the slots look at the target
(``slot_attention``): on the held-out windows, the patch marginal ``a`` on the patch under the
target pixel (as a multiple of the uniform 1/M), each slot's share of its mass on that patch
(the uniform share is 1/M) and how far the nearest slot's coordinate mean lies from the target.
A slot that localises the target puts a large share there; one that does not leaves its
coordinate mean where the rest of the image pulls it.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from reap.ch7b.dataset import GoalWindowBatches, load_goal_demonstrations
from reap.ch7b.train import load_policy, seeded_split
from reap.core.io import write_json_atomic
from reap.core.nn.repl import RePLModule
from reap.core.nn.windows import evenly_spaced

ACTION_NAMES = ("v_x", "v_y", "v_z", "v_yaw", "close")
RIDGE_ALPHAS = tuple(10.0**k for k in range(-3, 4))


@torch.no_grad()
def current_frame_features(policy, batches: GoalWindowBatches, windows: int, batch_size: int = 32):
    """(embedding, target pixel, action) of each window's current frame, for ``windows`` evenly
    spaced windows: the embedding the head receives, the normalised pixel and the normalised
    action the demonstration took there."""
    rows = evenly_spaced(len(batches), windows)
    now = policy.head.obs_horizon - 1
    embeddings, pixels, actions = [], [], []
    for i in range(0, len(rows), batch_size):
        batch = batches.batch(rows[i : i + batch_size])
        embeddings.append(policy.embed_batch(batch)[:, now].numpy())
        pixels.append(batch["pixels"][:, now].numpy())
        actions.append(policy.normalise_actions(batch["actions"])[:, now].numpy())
    return np.concatenate(embeddings), np.concatenate(pixels), np.concatenate(actions)


@torch.no_grad()
def slot_attention_arrays(encoder: RePLModule, images: torch.Tensor, target: torch.Tensor):
    """Per image: the patch marginal ``a`` on the patch under the target (as a multiple of the
    uniform 1/M), each slot's share of its mass on that patch (B, N), and each slot's mean
    patch centre (eq. 7.8's coordinates, (B, N, 2)), in the normalised [-1, 1] frame of
    ``target`` (B, 2)."""
    att = encoder.attend(images)
    h, w = att.grid
    centres = encoder.patch_coordinates(h, w, images.device)  # (M, 2), the pixel's [-1, 1] frame
    under = ((centres[None] - target[:, None]) ** 2).sum(-1).argmin(1)  # patch under the target
    rows = torch.arange(len(images))
    slot_xy = torch.einsum("bmn,mc->bnc", att.weights, centres)
    return (
        (att.marginal[rows, under] * att.marginal.shape[1]).numpy(),
        att.weights[rows, under].numpy(),
        slot_xy.numpy(),
    )


@torch.no_grad()
def slot_attention_on_target(policy, batches: GoalWindowBatches, windows: int, batch_size: int = 32) -> dict | None:
    """Medians over ``windows`` evenly spaced windows' current frames of where a RepL encoder's
    slots put their mass relative to the target pixel; None for any other encoder."""
    encoder = policy.encoder
    if not isinstance(encoder, RePLModule):
        return None
    now = policy.head.obs_horizon - 1
    rows = evenly_spaced(len(batches), windows)
    marginal, share, nearest = [], [], []
    for i in range(0, len(rows), batch_size):
        batch = batches.batch(rows[i : i + batch_size])
        target = batch["pixels"][:, now].float()
        m, s, slot_xy = slot_attention_arrays(encoder, batch["images"][:, now], target)
        marginal.append(m)
        share.append(s)
        nearest.append(np.linalg.norm(slot_xy - target[:, None].numpy(), axis=-1).min(axis=1))
    marginal, share, nearest = map(np.concatenate, (marginal, share, nearest))
    patches = encoder.grid[0] * encoder.grid[1]
    return {
        "patches": int(patches),
        "uniform_share": 1.0 / patches,
        "patch_marginal_on_target_vs_uniform": float(np.median(marginal)),
        "slot_mass_share_on_target": [float(v) for v in np.median(share, axis=0)],
        "nearest_slot_to_target": float(np.median(nearest)),  # normalised image units ([-1, 1] across)
    }


def held_out_r2(x_train, y_train, x_test, y_test) -> list[float]:
    """Per-column R^2 on the test rows of a ridge regression fitted on the training rows
    (penalty chosen by RidgeCV's leave-one-out on the training rows only)."""
    from sklearn.linear_model import RidgeCV
    from sklearn.metrics import r2_score
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    model = make_pipeline(StandardScaler(), RidgeCV(alphas=RIDGE_ALPHAS)).fit(x_train, y_train)
    return [float(v) for v in r2_score(y_test, model.predict(x_test), multioutput="raw_values")]


def goal_readout(
    model: str | Path,
    shards: Sequence[str | Path],
    *,
    valid_fraction: float,
    train_windows: int = 800,
    valid_windows: int = 200,
) -> dict:
    """The readout of one trained pipeline on the demonstrations it was trained on; the
    held-out demonstrations are the training's own (``valid_fraction`` and the seed's split)."""
    policy, meta = load_policy(model)
    train, valid = seeded_split(load_goal_demonstrations(shards), valid_fraction, meta["seed"])
    e_tr, p_tr, a_tr = current_frame_features(policy, GoalWindowBatches(train, policy), train_windows)
    valid_batches = GoalWindowBatches(valid, policy)
    e_va, p_va, a_va = current_frame_features(policy, valid_batches, valid_windows)
    pixel = held_out_r2(e_tr, p_tr, e_va, p_va)
    action = held_out_r2(e_tr, a_tr, e_va, a_va)
    return {
        "pipeline": meta["pipeline"],
        "mode": policy.goal["mode"],
        "variant": f"{meta['pipeline']}/{policy.goal['mode']}",
        "seed": meta["seed"],
        "model": str(model),
        "windows": {"train": len(e_tr), "valid": len(e_va)},
        "embedding_dim": int(e_tr.shape[1]),
        "target_pixel_r2": {"x": pixel[0], "y": pixel[1]},
        "action_r2": dict(zip(ACTION_NAMES, action, strict=True)),
        "slot_attention": slot_attention_on_target(policy, valid_batches, valid_windows),
    }


def write_goal_readout(model, shards, out, **kw) -> dict:
    result = goal_readout(model, shards, **kw)
    write_json_atomic(out, result)
    return result
