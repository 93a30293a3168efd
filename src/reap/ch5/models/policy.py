"""The composed chapter-5 policy: encoder -> bottleneck -> action head, one interface for all.

Whatever the variant, training calls ``loss(batch)`` and evaluation calls
``act(obs_history)``; Fig 5.9 calls ``embed(images)``.  The head decides how many frames
it reads and how many actions it returns (``obs_horizon``, ``action_horizon``,
``exec_horizon``); the data loader cuts windows of exactly those lengths.

Every head also reads the robot's proprioception (reap.sims.xarm.proprio: height, yaw,
gripper opening), normalised and concatenated to each frame's image embedding, as Fig 5.1
of the thesis concatenates them.  The spec's ``proprio`` lists the inputs; an empty list
gives an image-only policy.

Actions are learnt in normalised units (per-dimension mean/std of the training actions,
kept as buffers so a checkpoint carries them); ``act`` returns environment units with the
close trigger left continuous, for the evaluator to threshold.  The proprioceptive
features are normalised the same way (``proprio_mean``/``proprio_std``).
"""

from __future__ import annotations

import collections
import statistics
import time

import numpy as np
import torch
from torch import nn

from reap.sims.xarm.proprio import observation_proprio, proprio_dim


class Ch5Policy(nn.Module):
    def __init__(self, spec: dict, encoder: nn.Module, bottleneck: nn.Module, head: nn.Module):
        super().__init__()
        self.spec = spec
        self.name = spec.get("name") or "custom"
        self.image_shape = tuple(int(v) for v in spec["image_shape"])
        self.action_dim = int(spec["action_dim"])
        self.encoder, self.bottleneck, self.head = encoder, bottleneck, head
        self.register_buffer("action_mean", torch.zeros(self.action_dim))
        self.register_buffer("action_std", torch.ones(self.action_dim))
        self.proprio_keys = list(spec.get("proprio", []))
        self.proprio_dim = proprio_dim(self.proprio_keys)
        self.register_buffer("proprio_mean", torch.zeros(self.proprio_dim))
        self.register_buffer("proprio_std", torch.ones(self.proprio_dim))
        self.inference_seed = int(spec.get("seed", 0))
        self._generator = torch.Generator().manual_seed(self.inference_seed)

    # ------------------------------------------------------------------ horizons
    @property
    def obs_horizon(self) -> int:
        return self.head.obs_horizon

    @property
    def action_horizon(self) -> int:
        return self.head.action_horizon

    @property
    def exec_horizon(self) -> int:
        return self.head.exec_horizon

    # ------------------------------------------------------------------ set-up
    def set_action_stats(self, mean, std) -> None:
        """Per-dimension statistics used to normalise actions (act() undoes them)."""
        self.action_mean.copy_(torch.as_tensor(np.asarray(mean, dtype=np.float32)))
        self.action_std.copy_(torch.as_tensor(np.asarray(std, dtype=np.float32)))

    def set_proprio_stats(self, mean, std) -> None:
        """Per-feature statistics of the training proprioception (inputs are normalised by them)."""
        self.proprio_mean.copy_(torch.as_tensor(np.asarray(mean, dtype=np.float32).reshape(self.proprio_dim)))
        self.proprio_std.copy_(torch.as_tensor(np.asarray(std, dtype=np.float32).reshape(self.proprio_dim)))

    def fit_head_to_actions(self, normalised_actions) -> None:
        """What the head fits on the normalised training actions (N, A): BeT's k-means bins,
        Diffusion Policy's clip range (``ActionHead.fit_actions``)."""
        self.head.fit_actions(normalised_actions)

    def reset_rng(self, seed: int | None = None) -> None:
        """Restart the sampling generator act() uses when none is passed in."""
        seed = self.inference_seed if seed is None else int(seed)
        self._generator = torch.Generator().manual_seed(seed)

    def trainable_parameters(self) -> list[nn.Parameter]:
        return [p for p in self.parameters() if p.requires_grad]

    def tags(self) -> dict[str, str]:
        """Run tags for MLflow and table footnotes (which encoder weights were used)."""
        pre = getattr(self.encoder, "pretrained", None)
        return {
            "ch5_variant": self.name,
            "ch5_encoder": self.spec["encoder"]["type"],
            "ch5_bottleneck": self.spec["bottleneck"]["type"],
            "ch5_head": self.spec["head"]["type"],
            "ch5_proprio": ",".join(self.proprio_keys) or "none",
            "encoder_pretrained": "n/a" if pre is None else str(bool(pre)).lower(),
            "encoder_weights": str(getattr(self.encoder, "weights_source", "")),
        }

    # ------------------------------------------------------------------ forward parts
    def encode(self, images: torch.Tensor):
        """(N, 3, H, W) -> (flat embedding (N, D), bottleneck loss, bottleneck parts)."""
        z, aux, parts = self.bottleneck(self.encoder(images))
        return z.flatten(1), aux, parts

    @torch.no_grad()
    def precompute_features(self, images, batch_size: int = 256) -> torch.Tensor:
        """Frozen encoders only: (N, 3, H, W) -> encoder feature maps, computed once.

        A frozen encoder's output never changes, so training can read cached features
        (batch key ``features``) instead of running ResNet18 on every frame of every epoch.
        """
        if not getattr(self.encoder, "frozen", False):
            raise TypeError("features can only be cached for a frozen encoder")
        x = torch.as_tensor(images, dtype=torch.float32)
        return torch.cat([self.encoder(x[i : i + batch_size]) for i in range(0, len(x), batch_size)])

    def _with_proprio(self, emb: torch.Tensor, proprio: torch.Tensor | None) -> torch.Tensor:
        """(B, T, D) image embeddings -> (B, T, D + P) with the normalised proprioception."""
        if self.proprio_dim == 0:
            return emb
        if proprio is None:
            raise ValueError(f"{self.name}: the policy reads proprioception {self.proprio_keys}; none given")
        proprio = proprio.to(emb.dtype)
        if tuple(proprio.shape) != (*emb.shape[:2], self.proprio_dim):
            raise ValueError(
                f"{self.name}: expected proprio {(*emb.shape[:2], self.proprio_dim)}, got {tuple(proprio.shape)}"
            )
        return torch.cat([emb, (proprio - self.proprio_mean) / self.proprio_std], dim=-1)

    def encode_windows(self, obs: torch.Tensor, features: bool = False, proprio: torch.Tensor | None = None):
        """(B, T, ...) frames or cached features -> ((B, T, D + P) head input, aux loss, parts)."""
        b, t = obs.shape[:2]
        flat = obs.reshape(b * t, *obs.shape[2:])
        if features:
            z, aux, parts = self.bottleneck(flat)
            emb = z.flatten(1)
        else:
            emb, aux, parts = self.encode(flat)
        return self._with_proprio(emb.view(b, t, -1), proprio), aux, parts

    def loss(self, batch: dict):
        """batch: obs (B, T_obs, 3, H, W) in [0, 1], actions (B, T_act, A) normalised,
        proprio (B, T_obs, P) raw features (when the policy reads any).

        For a frozen encoder, ``features`` (B, T_obs, C, h, w) from precompute_features
        may replace ``obs``.  Returns (total loss, {part: float}), total = head + bottleneck.
        """
        actions = batch["actions"]
        use_features = "features" in batch
        if use_features and not getattr(self.encoder, "frozen", False):
            raise ValueError(f"{self.name}: cached features need a frozen encoder")
        obs = batch["features"] if use_features else batch["obs"]
        want_act = (self.action_horizon, self.action_dim)
        want_obs = (self.obs_horizon, *(obs.shape[2:] if use_features else self.image_shape))
        if tuple(obs.shape[1:]) != want_obs or tuple(actions.shape[1:]) != want_act:
            raise ValueError(
                f"{self.name}: expected obs (B, {want_obs}) and actions (B, {want_act}),"
                f" got {tuple(obs.shape)} and {tuple(actions.shape)}"
            )
        emb, aux, parts = self.encode_windows(obs, use_features, batch.get("proprio"))
        head_loss, head_parts = self.head.loss(emb, actions)
        total = head_loss + aux
        out = {k: float(v) for k, v in {**head_parts, **parts}.items()}
        out["head"] = float(head_loss.detach())
        out["bottleneck"] = float(aux.detach())
        out["total"] = float(total.detach())
        return total, out

    @torch.no_grad()
    def embed(self, images, batch_size: int = 512) -> torch.Tensor:
        """(N, 3, H, W) images -> (N, D) embeddings as the action decoder sees them.

        Run in eval mode (VQ codes without EMA updates, the VE mean), in batches; images
        are taken as act() takes frames (float in [0, 1] or uint8, CHW or HWC).
        """
        x = self._frames(images)
        was = self.training
        self.eval()
        try:
            dev = self.action_mean.device
            return torch.cat(
                [self.encode(x[i : i + batch_size].to(dev))[0].cpu() for i in range(0, len(x), batch_size)]
            )
        finally:
            self.train(was)

    # ------------------------------------------------------------------ acting
    def _frames(self, obs_history) -> torch.Tensor:
        """Frames (T, 3, H, W) float in [0, 1] from a frame, a list of frames or an array.

        uint8 frames are scaled by 1/255; HWC frames (H, W, 3) are transposed.
        """
        if isinstance(obs_history, (list, tuple)):
            obs_history = np.stack([np.asarray(f) for f in obs_history])
        x = torch.as_tensor(np.asarray(obs_history))
        if x.ndim == 3:
            x = x[None]
        c, h, w = self.image_shape
        if x.ndim == 4 and tuple(x.shape[1:]) == (h, w, c):
            x = x.permute(0, 3, 1, 2)
        if x.ndim != 4 or tuple(x.shape[1:]) != self.image_shape:
            raise ValueError(f"expected frames of shape {self.image_shape}, got {tuple(x.shape)}")
        x = x.float().div(255.0) if x.dtype == torch.uint8 else x.float()
        return x.contiguous()

    def _proprio_history(self, proprio, n_frames: int) -> torch.Tensor | None:
        """(T, P) float features matching the frames (None for an image-only policy, or none given:
        ``_with_proprio`` then says whether that is an error)."""
        if self.proprio_dim == 0 or proprio is None:
            return None
        p = torch.as_tensor(np.asarray(proprio, np.float32)).reshape(-1, self.proprio_dim)
        if p.shape[0] < n_frames:
            raise ValueError(f"{self.name}: {n_frames} frames but proprioception for {p.shape[0]}")
        return p[-n_frames:]

    def act(self, obs_history, generator: torch.Generator | None = None, proprio=None) -> np.ndarray:
        """Most recent frames (oldest first) -> (exec_horizon, A) actions in env units.

        ``proprio`` holds the raw proprioceptive features of the same steps, (T, P) or
        (P,) for one frame (``proprio_features``).  Only the last ``obs_horizon`` frames are
        read; a shorter history (episode start) is padded by repeating its first frame
        for heads that need a fixed number of frames.  Sampling heads draw from
        ``generator``, else from the policy's own seeded one.
        """
        frames = self._frames(obs_history)
        props = self._proprio_history(proprio, frames.shape[0])
        frames = frames[-self.obs_horizon :].to(self.action_mean.device)
        if props is not None:
            props = props[-self.obs_horizon :].to(self.action_mean.device)
        if frames.shape[0] < self.obs_horizon and self.head.fixed_history:
            missing = self.obs_horizon - frames.shape[0]
            frames = torch.cat([frames[:1].expand(missing, *frames.shape[1:]), frames])
            if props is not None:
                props = torch.cat([props[:1].expand(missing, -1), props])
        was = self.training
        self.eval()
        try:
            with torch.inference_mode():
                emb = self._with_proprio(self.encode(frames)[0][None], None if props is None else props[None])
                a = self.head.predict(emb, generator or self._generator)[0]
                a = a * self.action_std + self.action_mean
        finally:
            self.train(was)
        return a.cpu().numpy().astype(np.float32)


class RolloutAgent:
    """Step-by-step wrapper for rollouts: keeps the frame history and the action queue.

    ``step(obs)`` takes an XArmPickEnv observation dict (``rgb`` and the proprioception)
    and returns one action; for Diffusion Policy a new chunk is planned only when the
    previous ``exec_horizon`` actions have been executed (16 predicted, 8 run).
    """

    def __init__(self, policy: Ch5Policy, seed: int | None = None):
        self.policy = policy.eval()
        self.seed = seed
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self.frames = collections.deque(maxlen=self.policy.obs_horizon)
        self.proprio = collections.deque(maxlen=self.policy.obs_horizon)
        self.queue: collections.deque = collections.deque()
        s = seed if seed is not None else self.seed
        s = self.policy.inference_seed if s is None else int(s)
        self.generator = torch.Generator().manual_seed(s)

    def step(self, obs: dict) -> np.ndarray:
        self.frames.append(np.asarray(obs["rgb"]))
        self.proprio.append(observation_proprio(obs, self.policy.proprio_keys))
        if not self.queue:
            self.queue.extend(self.policy.act(list(self.frames), self.generator, proprio=np.stack(self.proprio)))
        return self.queue.popleft()


def count_parameters(policy: Ch5Policy) -> dict[str, int]:
    """Parameters per part; ``codebook`` counts the VQ codes (buffers, updated by EMA)."""
    n = {part: sum(p.numel() for p in getattr(policy, part).parameters()) for part in ("encoder", "bottleneck", "head")}
    codebook = getattr(policy.bottleneck, "codebook", None)
    n["codebook"] = 0 if codebook is None else int(codebook.numel())
    n["total"] = n["encoder"] + n["bottleneck"] + n["head"]
    n["trainable"] = sum(p.numel() for p in policy.trainable_parameters())
    return n


def inference_latency_ms(policy: Ch5Policy, repeats: int = 20, warmup: int = 3, seed: int = 0) -> float:
    """Median wall time of one act() call at batch 1 (one planning step), in ms.

    Thread count is the caller's business (torch.set_num_threads), so that the figure
    is reported for a stated setting.
    """
    g = torch.Generator().manual_seed(seed)
    frames = torch.rand((policy.obs_horizon, *policy.image_shape), generator=g).numpy()
    proprio = torch.rand((policy.obs_horizon, policy.proprio_dim), generator=g).numpy()
    for _ in range(warmup):
        policy.act(frames, g, proprio=proprio)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        policy.act(frames, g, proprio=proprio)
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)
