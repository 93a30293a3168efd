"""Diffusion Policy head (Chi et al. 2023): a FiLM-conditioned 1-D U-Net denoising action chunks.

The network follows diffusion_policy's ``ConditionalUnet1D``: residual
Conv1d-GroupNorm-Mish blocks whose features are modulated per channel (FiLM: scale and
bias) by the diffusion-step embedding concatenated with the observation features, a
stride-2 down path, two middle blocks, and an up path with skip connections.  The noise
schedule and the reverse step come from diffusers' ``DDPMScheduler``/``DDIMScheduler``
with diffusion policy's settings (squared-cosine betas, fixed-small variance).

What the denoiser predicts (``prediction_type``) is a parameter, as in diffusers:

* ``epsilon`` -- the noise, as the thesis and diffusion_policy do;
* ``sample`` -- the clean chunk x0 (3D Diffusion Policy, RDT);
* ``v_prediction`` -- the velocity sqrt(a) eps - sqrt(1 - a) x0 (lerobot offers it).

The choice matters at a CPU's step counts.  At high noise the epsilon target barely
depends on the observation (the noisy chunk is almost all noise, so predicting the noise
is nearly the identity), so a denoiser trained for a few hundred steps lays out the first
DDIM steps from the action marginal; an x0 model must read the observation at every
noise level.  ``reap ch5-probe-diffusion`` measures them (README, "Diffusion Policy's target").

Observation features are the last two frames' embeddings, each first projected by one
shared linear layer to ``obs_feature_dim`` (the role ResNet18's 512-D output plays in the
original), because conditioning every FiLM layer on 2 x 2,940 raw values would make the
network several times larger than the CPU budget allows.  ``obs_feature_dim: null``
conditions on the raw embeddings instead.

Clipping.  Actions are z-score normalised rather than scaled to [-1, 1], so the x0 clip
cannot be diffusion_policy's 1.  ``clip_sample_range: data`` (the default) clips at the
largest |normalised action| of the training data (``fit_actions`` sets it, a checkpoint
keeps it), so the clip never cuts a recorded action: the approach velocities of chapter 5
reach 6.7 standard deviations, where a fixed 4 capped them.  A number fixes the range,
``null`` turns clipping off.

Sampling.  ``sampler: ddim`` (the default) runs the reverse process with
``diffusers.DDIMScheduler`` (eta 0) on the same trained noise schedule, as
diffusion_policy's real-robot configurations do: with 16 of 100 steps, DDPM's stochastic
reverse steps (``sampler: ddpm``) are too coarse and leave noisy chunks, while DDIM is
built to skip steps.  Training is the same either way.

Training draws timesteps and noise from torch's global generator (seeded by the training
run); inference draws only from the ``generator`` it is given, so it is deterministic.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from reap.core.nn.diffusion_settings import CLIP_FROM_DATA, PREDICTION_TYPES, SAMPLERS, check_clip_sample_range
from reap.core.nn.heads.base import ActionHead


class SinusoidalPosEmb(nn.Module):
    def __init__(self, dim: int):
        super().__init__()
        self.dim = dim

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        half = self.dim // 2
        freq = torch.exp(torch.arange(half, device=t.device) * (-math.log(10000.0) / (half - 1)))
        arg = t.float()[:, None] * freq[None, :]
        return torch.cat([arg.sin(), arg.cos()], dim=-1)


class Conv1dBlock(nn.Sequential):
    def __init__(self, c_in: int, c_out: int, kernel_size: int, n_groups: int = 8):
        super().__init__(
            nn.Conv1d(c_in, c_out, kernel_size, padding=kernel_size // 2), nn.GroupNorm(n_groups, c_out), nn.Mish()
        )


class ConditionalResidualBlock1D(nn.Module):
    """Two conv blocks; between them the features are FiLM-modulated: scale * h + bias."""

    def __init__(self, c_in: int, c_out: int, cond_dim: int, kernel_size: int = 5, n_groups: int = 8):
        super().__init__()
        self.block1 = Conv1dBlock(c_in, c_out, kernel_size, n_groups)
        self.block2 = Conv1dBlock(c_out, c_out, kernel_size, n_groups)
        self.film = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * c_out))
        self.residual = nn.Conv1d(c_in, c_out, 1) if c_in != c_out else nn.Identity()
        self.c_out = c_out

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        h = self.block1(x)
        scale, bias = self.film(cond).view(-1, 2, self.c_out, 1).unbind(1)
        h = self.block2(scale * h + bias)
        return h + self.residual(x)


class ConditionalUnet1D(nn.Module):
    """sample (B, T, A), timestep (B,) and global_cond (B, G) -> the prediction (B, T, A): noise, x0 or v."""

    def __init__(
        self,
        input_dim: int,
        global_cond_dim: int,
        step_embed_dim: int = 64,
        down_dims=(64, 128, 256),
        kernel_size: int = 5,
        n_groups: int = 8,
    ):
        super().__init__()
        dims = [input_dim] + [int(d) for d in down_dims]
        self.step_encoder = nn.Sequential(
            SinusoidalPosEmb(step_embed_dim),
            nn.Linear(step_embed_dim, 4 * step_embed_dim),
            nn.Mish(),
            nn.Linear(4 * step_embed_dim, step_embed_dim),
        )
        cond = step_embed_dim + global_cond_dim
        in_out = list(zip(dims[:-1], dims[1:]))
        blk = lambda a, b: ConditionalResidualBlock1D(a, b, cond, kernel_size, n_groups)  # noqa: E731
        self.down = nn.ModuleList()
        for i, (a, b) in enumerate(in_out):
            last = i == len(in_out) - 1
            self.down.append(nn.ModuleList([blk(a, b), blk(b, b), nn.Identity() if last else nn.Conv1d(b, b, 3, 2, 1)]))
        self.mid = nn.ModuleList([blk(dims[-1], dims[-1]), blk(dims[-1], dims[-1])])
        self.up = nn.ModuleList()
        for i, (a, b) in enumerate(reversed(in_out[1:])):
            last = i == len(in_out) - 1
            self.up.append(
                nn.ModuleList([blk(2 * b, a), blk(a, a), nn.Identity() if last else nn.ConvTranspose1d(a, a, 4, 2, 1)])
            )
        self.final = nn.Sequential(
            Conv1dBlock(dims[1], dims[1], kernel_size, n_groups), nn.Conv1d(dims[1], input_dim, 1)
        )
        self.n_down = len(in_out) - 1

    def forward(self, sample, timestep, global_cond):
        x = sample.transpose(1, 2)
        if not torch.is_tensor(timestep) or timestep.ndim == 0:
            timestep = torch.as_tensor(timestep, device=x.device).reshape(1)
        cond = torch.cat([self.step_encoder(timestep.expand(x.shape[0])), global_cond], dim=-1)
        skips = []
        for res1, res2, down in self.down:
            x = res2(res1(x, cond), cond)
            skips.append(x)
            x = down(x)
        for m in self.mid:
            x = m(x, cond)
        for res1, res2, up in self.up:
            x = torch.cat([x, skips.pop()], dim=1)
            x = up(res2(res1(x, cond), cond))
        return self.final(x).transpose(1, 2)


def make_scheduler(
    num_train_timesteps: int,
    beta_schedule: str,
    clip_sample_range: float | None,
    sampler: str = "ddpm",
    prediction_type: str = "epsilon",
):
    """The noise schedule (DDPM, for training) or the reverse-process sampler of that schedule."""
    from diffusers import DDIMScheduler, DDPMScheduler

    if prediction_type not in PREDICTION_TYPES:
        raise ValueError(f"diffusion prediction_type must be one of {PREDICTION_TYPES}, got {prediction_type!r}")
    common = dict(
        num_train_timesteps=int(num_train_timesteps),
        beta_schedule=beta_schedule,
        prediction_type=prediction_type,
        clip_sample=clip_sample_range is not None,
        clip_sample_range=float(clip_sample_range or 1.0),
    )
    if sampler == "ddpm":
        return DDPMScheduler(variance_type="fixed_small", **common)
    if sampler == "ddim":
        return DDIMScheduler(set_alpha_to_one=True, steps_offset=0, **common)
    raise ValueError(f"diffusion sampler must be one of {SAMPLERS}, got {sampler!r}")


class DiffusionHead(ActionHead):
    def __init__(
        self,
        in_dim: int,
        action_dim: int = 5,
        obs_horizon: int = 2,
        pred_horizon: int = 16,
        action_steps: int = 8,
        num_train_timesteps: int = 100,
        num_inference_steps: int | None = None,
        obs_feature_dim: int | None = 256,
        down_dims=(64, 128, 256),
        step_embed_dim: int = 64,
        kernel_size: int = 5,
        n_groups: int = 8,
        beta_schedule: str = "squaredcos_cap_v2",
        clip_sample_range: float | str | None = CLIP_FROM_DATA,
        sampler: str = "ddim",
        prediction_type: str = "epsilon",
    ):
        super().__init__()
        n_down = len(down_dims) - 1
        if pred_horizon % (2**n_down):
            raise ValueError(f"pred_horizon {pred_horizon} must be divisible by 2^{n_down}")
        if obs_horizon - 1 + action_steps > pred_horizon:
            raise ValueError("executed actions run past the predicted horizon")
        self.obs_horizon, self.action_horizon = int(obs_horizon), int(pred_horizon)
        self.exec_horizon, self.action_dim = int(action_steps), int(action_dim)
        self.num_train_timesteps = int(num_train_timesteps)
        self.num_inference_steps = int(num_inference_steps or num_train_timesteps)
        self.obs_proj = nn.Linear(in_dim, obs_feature_dim) if obs_feature_dim else nn.Identity()
        feat = int(obs_feature_dim or in_dim)
        self.unet = ConditionalUnet1D(
            self.action_dim, feat * self.obs_horizon, step_embed_dim, down_dims, kernel_size, n_groups
        )
        self.beta_schedule = str(beta_schedule)
        self.prediction_type = str(prediction_type)
        self.clip_setting = check_clip_sample_range(clip_sample_range)
        # The data-derived clip range (inf until fit_actions): a buffer, so checkpoints keep it.
        self.register_buffer("action_bound", torch.tensor(math.inf))
        self.sampler_name = str(sampler)
        if self.sampler_name not in SAMPLERS:
            raise ValueError(f"diffusion sampler must be one of {SAMPLERS}, got {sampler!r}")
        self.scheduler = make_scheduler(num_train_timesteps, beta_schedule, None, "ddpm", self.prediction_type)
        self._sampler_key = None

    # ---- clipping and the reverse-process sampler
    def fit_actions(self, actions) -> None:
        """Record the largest |normalised training action| (N, A) or (..., A): the ``data`` clip range."""
        bound = float(torch.as_tensor(actions, dtype=torch.float32).abs().max())
        self.action_bound.fill_(bound)

    @property
    def clip_range(self) -> float | None:
        """The x0 clip the sampler applies (None: no clip; ``data`` before fit_actions: none)."""
        if self.clip_setting == CLIP_FROM_DATA:
            bound = float(self.action_bound)
            return bound if math.isfinite(bound) else None
        return self.clip_setting

    @property
    def sampler(self):
        """The reverse-process scheduler at the current clip range (rebuilt when it changes, e.g.
        after fit_actions or loading a checkpoint)."""
        key = self.clip_range
        if self._sampler_key != (key,):
            self._sampler = make_scheduler(
                self.num_train_timesteps, self.beta_schedule, key, self.sampler_name, self.prediction_type
            )
            self._sampler_key = (key,)
        return self._sampler

    # ---- training and inference
    def _cond(self, emb):
        if emb.shape[1] != self.obs_horizon:
            raise ValueError(f"diffusion head needs {self.obs_horizon} frames, got {emb.shape[1]}")
        return self.obs_proj(emb).flatten(1)

    def training_target(self, actions, noise, t) -> torch.Tensor:
        """What the denoiser regresses for clean chunks ``actions`` noised by ``noise`` at ``t``."""
        if self.prediction_type == "epsilon":
            return noise
        if self.prediction_type == "sample":
            return actions
        return self.scheduler.get_velocity(actions, noise, t)

    def loss(self, emb, actions):
        cond = self._cond(emb)
        noise = torch.randn_like(actions)
        t = torch.randint(0, self.num_train_timesteps, (actions.shape[0],), device=actions.device)
        noisy = self.scheduler.add_noise(actions, noise, t)
        mse = F.mse_loss(self.unet(noisy, t, cond), self.training_target(actions, noise, t))
        return mse, {"dp_denoise_mse": mse.detach()}

    def sample_chunk(self, emb, generator=None) -> torch.Tensor:
        """The whole denoised chunk (B, pred_horizon, A), by the sampler's reverse process."""
        cond = self._cond(emb)
        x = torch.randn((emb.shape[0], self.action_horizon, self.action_dim), generator=generator, dtype=emb.dtype).to(
            emb.device
        )
        sampler = self.sampler
        sampler.set_timesteps(self.num_inference_steps)
        for t in sampler.timesteps:
            out = self.unet(x, t.to(emb.device), cond)
            x = sampler.step(out, t, x, generator=generator).prev_sample
        return x

    def predict(self, emb, generator=None):
        start = self.obs_horizon - 1  # the current frame's action
        return self.sample_chunk(emb, generator)[:, start : start + self.exec_horizon]
