"""Whether pre-training on random trajectories helps (Table 4.2, finding 1): what the VAE hands the
joint stage, and what the joint stage makes of it, for one trained variant and seed.

    vae_stage  the model as the joint stage received it: stages 1-2 trained again with the
               run's own resolved spec and seed and no joint epochs.  Every stage draws its
               batches and noise from its own seeded generator, so these are the run's own
               stages 1-2 (on the CPU, bit for bit); the joint stage never updates the decoder,
               so the final decoder must equal this one, and ``reproduction`` says whether it does
    final      the trained model.pt: stage 2's decoder, an encoder moved by L_BC

For each, on the expert frames: a linear (ridge) probe from the encoder mean mu to the
mushroom's offset from the gripper, in the gripper's frame, and to the gripper's yaw (the
twist ends at a fixed world yaw, so the policy must see it), fitted on the training
episodes and scored on the held-out ones (those of ``train_metrics.json``); and the
held-out reconstruction error of decoder(mu).  Beside them: whether the random trajectories
visit the states the expert does (``coverage``), the joint stage's BC loss per epoch and
the VAE stages' validation loss, copied from ``train_metrics.json``, and the settings the
run trained with.  Everything is a deterministic function of the inputs on the CPU.
"""

from __future__ import annotations

import copy
import json
import logging
import os
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from reap.ch4.models.vae_bc import VAEBC, ModelConfig, load_checkpoint
from reap.core.io import write_json_atomic

log = logging.getLogger(__name__)

TARGETS = ("dx", "dy", "dz", "sin_yaw", "cos_yaw")
OFFSET_TARGETS = ("dx", "dy", "dz")
STATE_KEYS = ("ee_pos", "ee_yaw", "mushroom_pos")
# Penalty per training frame on standardised latents: small enough that a latent that holds a
# target linearly gives it back (R^2 near 1), large enough that a latent unit constant on the
# training frames cannot blow up the fit.
RIDGE_ALPHA = 1e-3
QUANTILES = (10, 50, 90)
NEAR_M = 0.01  # "covered": a random frame within 1 cm in (dx, dy, dz)
_BATCH = 256


# --------------------------------------------------------------------------------------
# What a frame's state says: the probe's targets
# --------------------------------------------------------------------------------------


def gripper_frame_offset(ee_pos, ee_yaw, mushroom_pos) -> np.ndarray:
    """(N, 3) mushroom position minus gripper position, turned by -yaw about z: what the
    eye-in-hand camera sees, whatever way the gripper points (metres)."""
    d = np.asarray(mushroom_pos, np.float64) - np.asarray(ee_pos, np.float64)
    yaw = np.asarray(ee_yaw, np.float64).reshape(-1)
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]], axis=1)


def probe_targets(states: dict) -> np.ndarray:
    """(N, 5) in the order of ``TARGETS``: dx, dy, dz [m] and sin, cos of the gripper's yaw."""
    yaw = np.asarray(states["ee_yaw"], np.float64).reshape(-1)
    offset = gripper_frame_offset(states["ee_pos"], yaw, states["mushroom_pos"])
    return np.column_stack([offset, np.sin(yaw), np.cos(yaw)])


# --------------------------------------------------------------------------------------
# The linear probe
# --------------------------------------------------------------------------------------


def ridge_fit_predict(train_x, train_y, test_x, alpha: float = RIDGE_ALPHA) -> np.ndarray:
    """Ridge regression from ``train_x`` to ``train_y``, predicted at ``test_x``.

    Features are standardised with the training frames' mean and std (a constant feature is
    only centred) and the targets centred, so the intercept is not penalised; the penalty is
    ``alpha`` per training frame.  Closed form in float64: the same numbers every run.
    """
    x = np.asarray(train_x, np.float64)
    y = np.asarray(train_y, np.float64)
    t = np.asarray(test_x, np.float64)
    one_target = y.ndim == 1
    y = y[:, None] if one_target else y
    mean, std = x.mean(axis=0), x.std(axis=0)
    std = np.where(std < 1e-12, 1.0, std)
    z, zt = (x - mean) / std, (t - mean) / std
    y_mean = y.mean(axis=0)
    n = len(x)
    gram = z.T @ z / n + alpha * np.eye(z.shape[1])
    w = np.linalg.solve(gram, z.T @ (y - y_mean) / n)
    pred = zt @ w + y_mean
    return pred[:, 0] if one_target else pred


def r2_scores(y, pred) -> list[float | None]:
    """Coefficient of determination per column against the held-out mean; None for a
    target constant on the held-out frames (nothing to explain)."""
    y = np.asarray(y, np.float64).reshape(len(y), -1)
    pred = np.asarray(pred, np.float64).reshape(len(y), -1)
    sse = ((y - pred) ** 2).sum(axis=0)
    sst = ((y - y.mean(axis=0)) ** 2).sum(axis=0)
    return [None if tot <= 1e-12 * len(y) else float(1.0 - err / tot) for err, tot in zip(sse, sst)]


def _probe_scores(mu_train, y_train, mu_val, y_val) -> dict:
    pred = ridge_fit_predict(mu_train, y_train, mu_val)
    r2 = dict(zip(TARGETS, r2_scores(y_val, pred)))
    err = pred - y_val
    rmse_mm = {k: float(1000.0 * np.sqrt(np.mean(err[:, i] ** 2))) for i, k in enumerate(OFFSET_TARGETS)}
    # the yaw the two probed components point at, against the true one, wrapped to +-180 deg
    yaw_err = np.arctan2(pred[:, 3], pred[:, 4]) - np.arctan2(y_val[:, 3], y_val[:, 4])
    yaw_err = (yaw_err + np.pi) % (2 * np.pi) - np.pi
    return {"r2": r2, "rmse_mm": rmse_mm, "rmse_deg": {"yaw": float(np.degrees(np.sqrt(np.mean(yaw_err**2))))}}


# --------------------------------------------------------------------------------------
# Reading frames and states
# --------------------------------------------------------------------------------------


def _read_expert(paths: Sequence[str], obs_key: str) -> list[dict]:
    """Every successful episode: its source (path, index among the file's successful
    episodes, as reap.ch4.datasets numbers them), uint8 images (T, C, H, W) and targets."""
    from reap.core.hdf5 import read_episodes

    episodes = []
    for path in paths:
        for index, ep in enumerate(read_episodes(path, keys=(obs_key, *STATE_KEYS), filter_key="successful")):
            missing = [k for k in STATE_KEYS if k not in ep["obs"]]
            if missing:
                raise ValueError(f"{path}: episode {index} has no obs/{', obs/'.join(missing)}")
            images = np.ascontiguousarray(np.asarray(ep["obs"][obs_key], np.uint8).transpose(0, 3, 1, 2))
            episodes.append({"source": (str(path), index), "images": images, "targets": probe_targets(ep["obs"])})
    return episodes


def _read_random_offsets(paths: Sequence[str]) -> np.ndarray:
    """(N, 3) gripper-frame offsets of every frame of every random-trajectory episode."""
    from reap.core.hdf5 import read_episodes

    parts = []
    for path in paths:
        for ep in read_episodes(path, keys=STATE_KEYS):
            parts.append(probe_targets(ep["obs"])[:, :3])
    if not parts:
        raise ValueError(f"no random-trajectory episodes in {list(paths)}")
    return np.concatenate(parts)


def _same_file(a: str, b: str) -> bool:
    return os.path.realpath(a) == os.path.realpath(b)


def _same_episodes(a, b) -> bool:
    return len(a) == len(b) and all(int(i) == int(j) and _same_file(p, q) for (p, i), (q, j) in zip(a, b))


def split_by_val_episodes(episodes: list[dict], val_episodes, metrics_path) -> tuple[list[dict], list[dict]]:
    """(training, held-out) episodes: held out are exactly those in ``val_episodes`` (the
    [path, index] pairs of train_metrics.json), the rest trained.  A held-out episode that is
    not among ``episodes`` means other data than the run's: an error naming the file."""
    wanted = [(str(p), int(i)) for p, i in val_episodes]
    if not wanted:
        raise ValueError(f"{metrics_path}: data.val_episodes is empty")
    key = lambda source: (os.path.realpath(source[0]), int(source[1]))  # one file, however it is named
    held_out = {key(w) for w in wanted}
    val = [ep for ep in episodes if key(ep["source"]) in held_out]
    train = [ep for ep in episodes if key(ep["source"]) not in held_out]
    found = {key(ep["source"]) for ep in val}
    missing = [w for w in wanted if key(w) not in found]
    if not val:
        raise ValueError(
            f"{metrics_path}: none of its {len(wanted)} held-out episodes (data.val_episodes) is a successful "
            f"episode of the expert data given ({sorted({ep['source'][0] for ep in episodes})})"
        )
    if missing:
        raise ValueError(
            f"{metrics_path}: {len(missing)} of its {len(wanted)} held-out episodes are not successful episodes "
            f"of the expert data given, e.g. {missing[0]}"
        )
    if not train:
        raise ValueError(f"{metrics_path}: every expert episode is held out; nothing to fit the probe on")
    return train, val


def _check_same_data(metrics: dict, metrics_path, random_paths, expert_paths, pretrain: bool) -> None:
    """Stages 1-2 are retrained on the data given: it must be the run's, file for file."""
    data = metrics.get("data", {})
    runs = [("expert", list(expert_paths), data.get("expert_paths", []))]
    if pretrain:
        runs.append(("random", list(random_paths), data.get("random_paths", [])))
    for kind, given, trained in runs:
        if len(given) != len(trained) or not all(_same_file(a, b) for a, b in zip(given, trained)):
            raise ValueError(
                f"{metrics_path}: the run trained on {kind} data {trained}, the probe was given {given} "
                "(stages 1-2 are retrained on the same files, in the same order)"
            )


# --------------------------------------------------------------------------------------
# The two models
# --------------------------------------------------------------------------------------


def _model(ckpt: dict) -> VAEBC:
    model = VAEBC(ModelConfig.from_dict(ckpt["config"]))
    model.load_state_dict(ckpt["state_dict"])
    return model.eval()


@torch.no_grad()
def encode(model: VAEBC, images: np.ndarray, *, recon: bool = False, desc: str = "encode"):
    """Encoder means (N, latent) float64 of uint8 (N, C, H, W) images and, with ``recon``, the
    mean squared error per pixel of decoder(mu) against the image (both in [0, 1])."""
    mus, sq, pixels = [], 0.0, 0
    for start in tqdm(range(0, len(images), _BATCH), desc=desc, unit="batch", leave=False):
        x = torch.from_numpy(images[start : start + _BATCH]).to(torch.float32).div_(255.0)
        mu, _ = model.encoder(x)
        mus.append(mu.double().numpy())
        if recon:
            sq += float((model.decoder(mu) - x).double().pow(2).sum())
            pixels += x.numel()
    mu = np.concatenate(mus) if mus else np.zeros((0, model.config.latent_dim))
    return (mu, sq / max(pixels, 1)) if recon else mu


def _flat(module: torch.nn.Module) -> torch.Tensor:
    return torch.cat([p.detach().double().flatten() for p in module.parameters()])


def retrain_vae_stage(
    variant: str, spec: dict, random_paths, expert_paths, seed: int, *, load_fn: Callable | None = None
) -> tuple[dict, dict]:
    """The checkpoint and metrics of the run's stages 1-2 alone: ``spec`` with no joint epochs,
    trained untracked into a temporary directory (removed afterwards)."""
    from reap.ch4.train import train_variant

    zero = copy.deepcopy(spec)
    zero["train"]["epochs"]["joint"] = 0
    with tempfile.TemporaryDirectory(prefix="reap-ch4-probe-") as tmp:
        out = train_variant(variant, zero, random_paths, expert_paths, seed, tmp, load_fn=load_fn, track=False)
        return load_checkpoint(out["model_path"]), out


# --------------------------------------------------------------------------------------
# The probe of one run
# --------------------------------------------------------------------------------------


def _quantiles(values) -> dict[str, float]:
    q = np.percentile(np.asarray(values, np.float64), QUANTILES)
    return {f"p{p}": float(v) for p, v in zip(QUANTILES, q)}


def _spread(offsets: np.ndarray) -> dict:
    """Quantiles of the horizontal gripper-to-mushroom distance and of dz, in mm."""
    return {
        "n_frames": int(len(offsets)),
        "horizontal_mm": _quantiles(1000.0 * np.hypot(offsets[:, 0], offsets[:, 1])),
        "dz_mm": _quantiles(1000.0 * offsets[:, 2]),
    }


def coverage(random_offsets: np.ndarray, expert_offsets: np.ndarray, val_offsets: np.ndarray) -> dict:
    """Do the random trajectories visit the expert's states?  The spread of both, and for each
    held-out expert frame the distance to the nearest random frame in (dx, dy, dz)."""
    from scipy.spatial import cKDTree

    nearest, _ = cKDTree(random_offsets).query(val_offsets, k=1)
    return {
        "random": _spread(random_offsets),
        "expert": _spread(expert_offsets),
        "radius_mm": 1000.0 * NEAR_M,
        "val_share_within_radius": float(np.mean(nearest <= NEAR_M)),
        "val_nearest_random_mm": _quantiles(1000.0 * nearest),
    }


def _rows(metrics: dict, stage: str, keys: Sequence[str]) -> list[dict]:
    return [
        {"epoch": int(row["epoch"]), **{k: row.get(k) for k in keys}}
        for row in metrics.get("stages", {}).get(stage, {}).get("epochs", [])
    ]


def _hyperparameters(spec: dict) -> dict:
    t = spec["train"]
    return {
        "lr": float(t["lr"]),
        "latent_dim": int(t["latent_dim"]),
        "kl_weight": float(t["kl_weight"]),
        "batch_size": int(t["batch_size"]),
        "epochs": {k: int(v) for k, v in t["epochs"].items()},
    }


def probe_variant(
    model_path,
    metrics_path,
    random_paths: Sequence,
    expert_paths: Sequence,
    out,
    *,
    load_fn: Callable | None = None,
) -> dict:
    """Probe one trained run (its model.pt and train_metrics.json) and write ``out`` (probe.json).

    ``expert_paths`` (and, for a random_expert variant, ``random_paths``) must be the files
    the run trained on, in the same order; ``random_paths`` are the random trajectories of
    the variant's randomisation, given for an expert_only variant too, so that coverage is
    always reported.  ``load_fn`` is handed to reap.ch4.train.train_variant.
    """
    model_path, metrics_path = str(model_path), str(metrics_path)
    random_paths, expert_paths = [str(p) for p in random_paths], [str(p) for p in expert_paths]
    if not random_paths:
        raise ValueError("probe_variant: no random-trajectory data given (coverage needs it for every variant)")
    ckpt = load_checkpoint(model_path)
    meta = ckpt.get("meta", {})
    if "spec" not in meta:
        raise ValueError(f"{model_path}: the checkpoint's meta has no training spec")
    spec, variant, seed = meta["spec"], str(meta["variant"]), int(meta["seed"])
    metrics = json.loads(Path(metrics_path).read_text(encoding="utf-8"))
    if (metrics.get("variant"), metrics.get("seed")) != (variant, seed):
        raise ValueError(
            f"{metrics_path} is of {metrics.get('variant')} seed {metrics.get('seed')}, "
            f"{model_path} of {variant} seed {seed}"
        )
    pretrain = bool(spec["pretrain_random"])
    _check_same_data(metrics, metrics_path, random_paths, expert_paths, pretrain)
    obs_key = spec["observation"]

    # the held-out episodes first: data that is not the run's fails before anything trains
    log.info("%s: reading expert frames and states", variant)
    train_eps, val_eps = split_by_val_episodes(
        _read_expert(expert_paths, obs_key), metrics["data"]["val_episodes"], metrics_path
    )
    images = {s: np.concatenate([ep["images"] for ep in eps]) for s, eps in (("train", train_eps), ("val", val_eps))}
    targets = {s: np.concatenate([ep["targets"] for ep in eps]) for s, eps in (("train", train_eps), ("val", val_eps))}
    n_episodes = {"train": len(train_eps), "val": len(val_eps)}
    del train_eps, val_eps  # their frames are in images and targets now
    log.info("%s seed %d: stages 1-2 again, without the joint stage", variant, seed)
    vae_ckpt, vae_metrics = retrain_vae_stage(
        variant, spec, random_paths if pretrain else [], expert_paths, seed, load_fn=load_fn
    )
    models = {"vae_stage": _model(vae_ckpt), "final": _model(ckpt)}
    decoder_diff = max(
        float((a.detach() - b.detach()).abs().max())
        for a, b in zip(models["vae_stage"].decoder.parameters(), models["final"].decoder.parameters())
    )
    enc_vae, enc_final = _flat(models["vae_stage"].encoder), _flat(models["final"].encoder)
    reproduction = {
        "decoder_max_abs_diff": decoder_diff,
        "decoder_identical": decoder_diff == 0.0,
        "val_split_identical": _same_episodes(vae_metrics["data"]["val_episodes"], metrics["data"]["val_episodes"]),
    }
    if not (reproduction["decoder_identical"] and reproduction["val_split_identical"]):
        log.warning("%s: stages 1-2 were not reproduced exactly: %s", variant, reproduction)

    scores = {}
    for name, model in models.items():
        mu_train = encode(model, images["train"], desc=f"{name} train")
        mu_val, recon = encode(model, images["val"], recon=True, desc=f"{name} val")
        scores[name] = {**_probe_scores(mu_train, targets["train"], mu_val, targets["val"]), "recon_mse_val": recon}

    log.info("%s: coverage of the expert's states by %d random-trajectory files", variant, len(random_paths))
    expert_offsets = np.concatenate([targets["train"][:, :3], targets["val"][:, :3]])
    cover = {
        "randomisation": spec.get("randomisation"),
        "random_paths": random_paths,
        **coverage(_read_random_offsets(random_paths), expert_offsets, targets["val"][:, :3]),
    }

    result = {
        "chapter": "ch4",
        "variant": variant,
        "seed": seed,
        "approach": spec.get("approach"),
        "randomisation": spec.get("randomisation"),
        "observation": obs_key,
        "pretrain_random": pretrain,
        "model": model_path,
        "metrics": metrics_path,
        "hyperparameters": _hyperparameters(spec),
        "data": {
            "expert_paths": expert_paths,
            "n_train_episodes": n_episodes["train"],
            "n_val_episodes": n_episodes["val"],
            "n_train_frames": int(len(images["train"])),
            "n_val_frames": int(len(images["val"])),
        },
        "probe": {"targets": list(TARGETS), "ridge_alpha": RIDGE_ALPHA, "features": "encoder mean mu"},
        "models": scores,
        "reproduction": reproduction,
        "coverage": cover,
        "stages": {
            "random_vae": {
                "skipped": not pretrain,
                "epochs": _rows(metrics, "random_vae", ("val_vae_loss",)),
            },
            "expert_vae": {"epochs": _rows(metrics, "expert_vae", ("val_vae_loss",))},
            "joint": {
                "epochs": _rows(metrics, "joint", ("train_bc_loss", "val_bc_loss")),
                "val_bc_loss": metrics.get("val_bc_loss"),
                "encoder_relative_change": float((enc_final - enc_vae).norm() / enc_vae.norm().clamp_min(1e-12)),
            },
        },
    }
    write_json_atomic(out, result)
    log.info(
        "%s: probe R^2 dx/dy vae_stage %s, final %s; recon %.4g -> %.4g; %.0f%% of held-out frames covered -> %s",
        variant,
        _fmt(scores["vae_stage"]["r2"]),
        _fmt(scores["final"]["r2"]),
        scores["vae_stage"]["recon_mse_val"],
        scores["final"]["recon_mse_val"],
        100 * cover["val_share_within_radius"],
        out,
    )
    return result


def _fmt(r2: dict) -> str:
    return "/".join("-" if r2[k] is None else f"{r2[k]:.2f}" for k in ("dx", "dy"))
