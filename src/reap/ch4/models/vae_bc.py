"""Chapter-4 model: a convolutional VAE representation plus an MLP behavioural-cloning head.

The head reads u = g_mu(o), the encoder mean (eq. 4.3), never a sample, so the action is
a deterministic function of the image.  Actions are regressed in normalised units (per-dim
mean/std of the training actions); the checkpoint carries those statistics so that
``Policy.act`` returns actions in the environment's own units.

Checkpoint format (a dict written with torch.save, loadable with ``weights_only=True``):
    format, format_version, config (architecture), obs_key, action_mean, action_std
    (float32 tensors, shape (action_dim,)), state_dict, meta (variant, seed, spec, ...).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn

from reap.ch4.models.conv_vae import IMAGE_SHAPE, ConvDecoder, ConvEncoder, reparameterise
from reap.ch4.models.mlp import MLPHead
from reap.core import checkpoint
from reap.core.checkpoint import atomic_torch_save

CHECKPOINT_FORMAT = "reap.vae_bc"
CHECKPOINT_VERSION = 1
OBS_KEYS = ("gray", "depth")


@dataclass
class ModelConfig:
    """Architecture only; training settings live in the training spec."""

    image_shape: tuple = IMAGE_SHAPE
    channels: tuple = (16, 32, 64, 64)
    latent_dim: int = 32
    hidden: tuple = (256, 256)
    action_dim: int = 8

    @classmethod
    def from_train(cls, t: dict) -> ModelConfig:
        """The architecture a resolved spec's ``train`` block names."""
        return cls(channels=tuple(t["channels"]), latent_dim=t["latent_dim"], hidden=tuple(t["hidden"]))

    def to_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> ModelConfig:
        return cls(
            image_shape=tuple(int(v) for v in d["image_shape"]),
            channels=tuple(int(v) for v in d["channels"]),
            latent_dim=int(d["latent_dim"]),
            hidden=tuple(int(v) for v in d["hidden"]),
            action_dim=int(d["action_dim"]),
        )


class VAEBC(nn.Module):
    """Encoder g, decoder and BC head; the training stages pick which parts they update."""

    def __init__(self, config: ModelConfig | None = None):
        super().__init__()
        self.config = config or ModelConfig()
        c = self.config
        self.encoder = ConvEncoder(c.image_shape, c.channels, c.latent_dim)
        self.decoder = ConvDecoder(c.image_shape, c.channels, c.latent_dim)
        self.head = MLPHead(c.latent_dim, c.hidden, c.action_dim)

    def forward_vae(self, x: torch.Tensor, generator: torch.Generator | None = None):
        """(reconstruction, mu, logvar) for the VAE loss of stages 1 and 2."""
        mu, logvar = self.encoder(x)
        return self.decoder(reparameterise(mu, logvar, generator)), mu, logvar

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Normalised action from the encoder mean (stage 3 and inference)."""
        mu, _ = self.encoder(x)
        return self.head(mu)


def bc_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Eq. 4.3: squared error summed over action dimensions, averaged over samples."""
    return (pred - target).pow(2).sum(1).mean()


def count_parameters(model: VAEBC) -> dict[str, int]:
    """Parameter counts per part; 'policy' is what runs at inference (encoder + head)."""
    n = {name: sum(p.numel() for p in getattr(model, name).parameters()) for name in ("encoder", "decoder", "head")}
    n["policy"] = n["encoder"] + n["head"]
    n["total"] = n["encoder"] + n["decoder"] + n["head"]
    return n


def action_stats(actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-dimension mean and std; a constant dimension gets std 1 so it is left unscaled."""
    actions = np.asarray(actions, dtype=np.float64)
    mean = actions.mean(axis=0)
    std = actions.std(axis=0)
    std = np.where(std < 1e-6, 1.0, std)
    return mean.astype(np.float32), std.astype(np.float32)


def make_checkpoint(model: VAEBC, obs_key: str, action_mean, action_std, meta: dict | None = None) -> dict:
    if obs_key not in OBS_KEYS:
        raise ValueError(f"obs_key must be one of {OBS_KEYS}, got {obs_key!r}")
    return {
        "format": CHECKPOINT_FORMAT,
        "format_version": CHECKPOINT_VERSION,
        "config": model.config.to_dict(),
        "obs_key": obs_key,
        "action_mean": torch.as_tensor(np.asarray(action_mean, dtype=np.float32)).clone(),
        "action_std": torch.as_tensor(np.asarray(action_std, dtype=np.float32)).clone(),
        "state_dict": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
        "meta": dict(meta or {}),
    }


def save_checkpoint(path, model: VAEBC, obs_key: str, action_mean, action_std, meta: dict | None = None) -> None:
    """Write the checkpoint atomically (tmp file + os.replace)."""
    atomic_torch_save(make_checkpoint(model, obs_key, action_mean, action_std, meta), path)


def load_checkpoint(path) -> dict:
    return checkpoint.load_checkpoint(path, CHECKPOINT_FORMAT, CHECKPOINT_VERSION)


class Policy:
    """What the evaluator needs: ``act(uint8 image) -> float32 actions`` and ``obs_key``.

    The close trigger (action[6]) is returned unthresholded; the evaluator thresholds it.
    """

    def __init__(self, model: VAEBC, obs_key: str, action_mean, action_std):
        self.model = model.eval()
        self.obs_key = obs_key
        self._mean = torch.as_tensor(np.asarray(action_mean, dtype=np.float32))
        self._std = torch.as_tensor(np.asarray(action_std, dtype=np.float32))
        self._shape = tuple(model.config.image_shape)

    @property
    def image_shape(self) -> tuple[int, int, int]:
        """(C, H, W) the network reads."""
        return self._shape

    @property
    def action_mean(self) -> torch.Tensor:
        return self._mean

    @property
    def action_std(self) -> torch.Tensor:
        return self._std

    @classmethod
    def from_checkpoint(cls, ckpt: dict) -> Policy:
        model = VAEBC(ModelConfig.from_dict(ckpt["config"]))
        model.load_state_dict(ckpt["state_dict"])
        return cls(model, ckpt["obs_key"], ckpt["action_mean"], ckpt["action_std"])

    def _to_tensor(self, image: np.ndarray) -> torch.Tensor:
        """A uint8 (H, W, C) observation, as the environment gives it, to the network's (1, C, H, W)."""
        image = np.asarray(image)
        channels, height, width = self._shape
        if image.shape != (height, width, channels):
            raise ValueError(f"expected an image of shape {(height, width, channels)} (H, W, C), got {image.shape}")
        if image.dtype != np.uint8:
            raise TypeError(f"expected a uint8 image (0..255), got {image.dtype}")
        x = torch.from_numpy(np.ascontiguousarray(image)).to(torch.float32).div_(255.0)
        return x.permute(2, 0, 1).unsqueeze(0)

    def act(self, image: np.ndarray) -> np.ndarray:
        """One observation -> de-normalised action of shape (action_dim,), float32."""
        x = self._to_tensor(image)
        with torch.inference_mode():
            a = self.model(x)[0] * self._std + self._mean
        return a.numpy().astype(np.float32, copy=False)


def load_policy(path) -> Policy:
    """Rebuild the policy from a checkpoint written by save_checkpoint."""
    return Policy.from_checkpoint(load_checkpoint(path))
