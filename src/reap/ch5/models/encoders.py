"""Image encoders of chapter 5: both map (N, 3, H, W) images in [0, 1] to a feature map.

Every encoder returns a feature map (N, C, h, w) rather than a flat vector, so that the
bottleneck (FC, VQ or variational) can act per spatial position and the flattened
embedding size C*h*w is the same whichever bottleneck follows.

* ``ConvResidualEncoder`` -- the thesis's lean encoder: two residual blocks with 20 and
  10 3x3 filters, each downsampling by stride 2.  On 56x84 RGB it gives 10 x 14 x 21 =
  2,940 values, the embedding size of section 5.3.
* ``FrozenResNet18Encoder`` -- VanillaBeT's representation (Shafiullah et al. 2022): a
  torchvision ResNet18 without its classifier, frozen.  Weights are never downloaded: a
  local state-dict file may be given, and ``pretrained`` says whether one was, so that
  tables and run tags can state when the network ran with random weights.
"""

from __future__ import annotations

import logging
from pathlib import Path

import torch
from torch import nn

from reap.ch5.architecture import IMAGE_SHAPE

log = logging.getLogger(__name__)

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


class ResidualBlock(nn.Module):
    """Basic ResNet block that downsamples: conv(stride s)-BN-ReLU-conv-BN + 1x1 skip, ReLU."""

    def __init__(self, c_in: int, c_out: int, kernel_size: int = 3, stride: int = 2):
        super().__init__()
        pad = kernel_size // 2
        self.conv1 = nn.Conv2d(c_in, c_out, kernel_size, stride=stride, padding=pad, bias=False)
        self.bn1 = nn.BatchNorm2d(c_out)
        self.conv2 = nn.Conv2d(c_out, c_out, kernel_size, stride=1, padding=pad, bias=False)
        self.bn2 = nn.BatchNorm2d(c_out)
        self.skip = nn.Sequential(nn.Conv2d(c_in, c_out, 1, stride=stride, bias=False), nn.BatchNorm2d(c_out))
        self.act = nn.ReLU()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.act(self.bn1(self.conv1(x)))
        y = self.bn2(self.conv2(y))
        return self.act(y + self.skip(x))


class ConvResidualEncoder(nn.Module):
    """Stack of downsampling residual blocks (thesis: channels (20, 10), 3x3, stride 2)."""

    pretrained = None  # trained from scratch; the tag only applies to ResNet18
    weights_source = "trained from scratch"
    frozen = False

    def __init__(self, image_shape=IMAGE_SHAPE, channels=(20, 10), kernel_size: int = 3, stride: int = 2):
        super().__init__()
        c = int(image_shape[0])
        blocks = []
        for c_out in channels:
            blocks.append(ResidualBlock(c, int(c_out), int(kernel_size), int(stride)))
            c = int(c_out)
        self.blocks = nn.Sequential(*blocks)
        self.out_channels = c

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        # NCHW on purpose.  channels_last input would double CPU training throughput here,
        # but with torch 2.14.1 its convolution backward corrupts the heap for some small
        # layer widths and batches (e.g. channels (4, 2) at batch 16: "corrupted size vs.
        # prev_size"), so the speed is not worth the risk.
        return self.blocks(images)


def _load_resnet_state(path) -> dict:
    """A torchvision-format ResNet18 state dict from a local file (plain or wrapped)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"resnet18 weights file not found: {path}")
    state = torch.load(path, map_location="cpu", weights_only=True)
    if isinstance(state, dict) and "state_dict" in state and isinstance(state["state_dict"], dict):
        state = state["state_dict"]
    if not isinstance(state, dict):
        raise ValueError(f"{path}: expected a ResNet18 state dict")
    return state


class FrozenResNet18Encoder(nn.Module):
    """torchvision ResNet18 up to global average pooling (512 x 1 x 1), never trained.

    Frozen means: no parameter requires grad, the forward runs without autograd, and the
    BatchNorm layers stay in eval mode even when the surrounding policy is put in train
    mode, so their running statistics never move either.
    """

    frozen = True

    def __init__(self, image_shape=IMAGE_SHAPE, weights: str | None = None, quiet: bool = False):
        super().__init__()
        import torchvision

        if int(image_shape[0]) != 3:
            raise ValueError("ResNet18 expects RGB input (3 channels)")
        net = torchvision.models.resnet18(weights=None)
        if weights:
            state = _load_resnet_state(weights)
            missing, unexpected = net.load_state_dict(state, strict=False)
            missing = [k for k in missing if not k.startswith("fc.")]
            if missing or unexpected:
                raise ValueError(
                    f"{weights}: not a ResNet18 state dict (missing {missing[:3]}, unexpected {list(unexpected)[:3]})"
                )
            self.pretrained = True
            self.weights_source = str(weights)
        else:
            if not quiet:  # quiet when a checkpoint's own weights are about to be loaded
                log.warning(
                    "ResNet18 encoder runs WITHOUT pretrained weights (random init, frozen):"
                    " no local weights file was given and nothing is downloaded"
                )
            self.pretrained = False
            self.weights_source = "none (random init)"
        self.net = nn.Sequential(*list(net.children())[:-1])  # drop the classifier
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)
        self.out_channels = 512
        for p in self.net.parameters():
            p.requires_grad_(False)
        self.net.eval()

    def train(self, mode: bool = True):
        super().train(mode)
        self.net.eval()  # frozen BatchNorm statistics, whatever the caller asks
        return self

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            return self.net((images - self.mean) / self.std)


def build_encoder(cfg: dict, image_shape, load_weights: bool = True) -> nn.Module:
    """Encoder from a resolved encoder spec (see builder.resolve_spec).

    ``load_weights=False`` skips reading the ResNet18 weights file: a checkpoint already
    holds the weights, and the file need not exist where the checkpoint is loaded.
    """
    kind = cfg["type"]
    if kind == "conv_residual":
        return ConvResidualEncoder(image_shape, cfg["channels"], cfg["kernel_size"], cfg["stride"])
    if kind == "resnet18_frozen":
        if not load_weights:
            return FrozenResNet18Encoder(image_shape, None, quiet=True)
        return FrozenResNet18Encoder(image_shape, cfg.get("weights"))
    raise ValueError(f"unknown encoder type {kind!r}")
