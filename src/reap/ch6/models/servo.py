"""Chapter-6 target-position models behind one interface: loss(batch), predict(history), embed(frames).

Outputs are in units of `target_scale` metres (1 cm by default) and the z reading is
standardised, (z - z_offset) / z_scale, so the regression works on numbers near one;
`predict` returns metres, ready for Eq. 6.4 (reap.ch6.servoing).

A batch is {"images": (B, T, 3, H, W) float in [0, 1], "z": (B, T) m, "targets": (B, 3) m,
the target at the last frame}.  T is the model's `history` (5 for the LSTM models, 1 for
cnn-c2f; a longer history is cut to its last frames).

Loss (Eq. 6.3): L = L_TP + beta L_VQ + lambda L_IR, with L_TP the mean squared error of
the target position (Eq. 6.1), L_VQ the commitment loss (beta is applied inside the
quantiser) and L_IR the per-pixel binary cross-entropy of the reconstructed current
frame (Eq. 6.2).  Each frame is the current frame of its own window, so over an epoch
every frame is reconstructed once: the thesis's sum over time steps.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from reap.ch6.models.nets import CoarseCNN, ImageDecoder, ImageEncoder, TargetPositionDecoder
from reap.ch6.models.vq import ChunkedVectorQuantizerEMA


def frames_tensor(images) -> torch.Tensor:
    """(..., H, W, 3) uint8 or float [0, 1] -> (..., 3, H, W) float32 in [0, 1]."""
    x = torch.as_tensor(np.asarray(images))
    x = x.float().div_(255.0) if x.dtype == torch.uint8 else x.float()
    return x.movedim(-1, -3).contiguous()


class ServoModel(nn.Module):
    """Shared plumbing: scaling, numpy prediction for the servo loop, embeddings."""

    def __init__(self, spec: dict):
        super().__init__()
        self.spec = spec
        self.name = spec["name"]
        self.history = int(spec["history"])
        self.image_shape = tuple(spec["image_shape"])
        self.target_scale = float(spec["target_scale"])
        self.z_scale = float(spec["z_scale"])
        self.z_offset = float(spec["z_offset"])

    def z_input(self, z: torch.Tensor) -> torch.Tensor:
        """The z reading as the networks read it: (z - z_offset) / z_scale."""
        return (z - self.z_offset) / self.z_scale

    def forward_batch(
        self, images: torch.Tensor, z: torch.Tensor, reconstruct: bool = False
    ) -> dict:  # pragma: no cover - abstract
        raise NotImplementedError

    def loss(self, batch: dict):
        images, z = batch["images"][:, -self.history :], batch["z"][:, -self.history :]
        out = self.forward_batch(images, z, reconstruct=True)
        tp = F.mse_loss(out["pred"], batch["targets"] / self.target_scale)
        total = tp + out["vq_loss"]
        parts = {"tp": tp.detach(), "vq": out["vq_loss"].detach(), **out["parts"]}
        if out.get("recon") is not None:
            ir = F.binary_cross_entropy(out["recon"], images[:, -1])
            total = total + self.lambda_rec * ir
            parts["ir"] = ir.detach()
        parts["total"] = total.detach()
        # Position error in mm, the figure tuning and the tables compare.
        with torch.no_grad():
            err = (out["pred"] * self.target_scale - batch["targets"]).norm(dim=1) * 1e3
            parts["tp_error_mm"] = err.mean()
        return total, {k: float(v) for k, v in parts.items()}

    @torch.no_grad()
    def predict_batch(self, images: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """Target positions in metres for (B, T, 3, H, W) images and (B, T) z readings."""
        return self.forward_batch(images[:, -self.history :], z[:, -self.history :])["pred"] * self.target_scale

    @torch.no_grad()
    def predict(self, images, z) -> np.ndarray:
        """One prediction (3,) m from the frame history (T, H, W, 3) uint8 and z (T,), oldest first."""
        x = frames_tensor(images)[None]
        zz = torch.as_tensor(np.asarray(z, np.float32)).reshape(1, -1)
        return self.predict_batch(x, zz)[0].double().numpy()

    @torch.no_grad()
    def embed(self, images, batch_size: int = 256) -> np.ndarray:
        """(N, D) embeddings of frames (N, H, W, 3): what the target-position decoder reads."""
        out = []
        for i in range(0, len(images), batch_size):
            out.append(self.embed_frames(frames_tensor(images[i : i + batch_size])).numpy())
        return np.concatenate(out) if out else np.zeros((0, 0), np.float32)


class VQServoNet(ServoModel):
    """vq-rec (with the Image Decoder) and vq-norec (without)."""

    def __init__(self, spec: dict):
        super().__init__(spec)
        enc, vq, dec = spec["encoder"], spec["vq"], spec["decoder"]
        self.encoder = ImageEncoder(enc["channels"], enc["kernels"], enc["stride"])
        self.quantiser = ChunkedVectorQuantizerEMA(
            self.encoder.out_channels,
            vq["codebook_size"],
            vq["code_dim"],
            vq["decay"],
            vq["beta"],
            vq["eps"],
            vq["init"],
            spec["seed"],
            restart_below=vq["restart_below"],
        )
        c, h, w = self.image_shape
        with torch.no_grad():
            grid = self.encoder(torch.zeros(1, c, h, w)).shape[2:]
        self.grid = (int(grid[0]), int(grid[1]))
        self.embedding_dim = int(vq["code_dim"]) * self.grid[0] * self.grid[1]
        self.decoder = TargetPositionDecoder(self.embedding_dim + 1, dec["hidden"])
        self.reconstruction = bool(spec["reconstruction"])
        self.lambda_rec = float(spec["lambda_rec"]) if self.reconstruction else 0.0
        self.image_decoder = (
            ImageDecoder(
                vq["code_dim"], spec["image_decoder"]["channels"], spec["image_decoder"]["kernels"], enc["stride"]
            )
            if self.reconstruction
            else None
        )

    def quantise(self, frames: torch.Tensor):
        return self.quantiser(self.encoder(frames))

    def forward_batch(self, images: torch.Tensor, z: torch.Tensor, reconstruct: bool = False) -> dict:
        b, t = images.shape[:2]
        q, vq_loss, parts = self.quantise(images.reshape(b * t, *images.shape[2:]))
        seq = torch.cat([q.reshape(b, t, -1), self.z_input(z).reshape(b, t, 1)], dim=2)
        out = {"pred": self.decoder(seq), "vq_loss": vq_loss, "parts": parts, "recon": None}
        if self.image_decoder is not None and reconstruct:
            out["recon"] = self.image_decoder(q.reshape(b, t, *q.shape[1:])[:, -1])
        return out

    def embed_frames(self, frames: torch.Tensor) -> torch.Tensor:
        was = self.training
        self.eval()
        try:
            return self.quantise(frames)[0].flatten(1)
        finally:
            self.train(was)

    @torch.no_grad()
    def reconstruct(self, images) -> np.ndarray:
        """Reconstructions (N, H, W, 3) float of frames (N, H, W, 3) (vq-rec only)."""
        if self.image_decoder is None:
            raise ValueError(f"{self.name} has no image decoder")
        q = self.quantise(frames_tensor(images))[0]
        return self.image_decoder(q).movedim(1, -1).numpy()


class C2FServoNet(ServoModel):
    """cnn-c2f: the coarse-to-fine CNN regressor, one frame (+ z)."""

    lambda_rec = 0.0

    def __init__(self, spec: dict):
        super().__init__(spec)
        cfg = spec["cnn"]
        self.net = CoarseCNN(
            self.image_shape, cfg["channels"], cfg["kernel"], cfg["stride"], cfg["hidden"], cfg["use_z"]
        )
        self.embedding_dim = self.net.feature_dim

    def forward_batch(self, images: torch.Tensor, z: torch.Tensor, reconstruct: bool = False) -> dict:
        pred = self.net(images[:, -1], self.z_input(z[:, -1]))
        return {"pred": pred, "vq_loss": pred.new_zeros(()), "parts": {}, "recon": None}

    def embed_frames(self, frames: torch.Tensor) -> torch.Tensor:
        return self.net.embed(frames)


def count_parameters(model: nn.Module) -> dict[str, int]:
    """Parameters per top-level part, the total, and the VQ codebook (a buffer, moved by EMA)."""
    n = {name: sum(p.numel() for p in child.parameters()) for name, child in model.named_children()}
    n = {k: v for k, v in n.items() if v}
    n["total"] = sum(p.numel() for p in model.parameters())
    codebook = getattr(getattr(model, "quantiser", None), "codebook", None)
    n["codebook"] = 0 if codebook is None else int(codebook.numel())
    return n
