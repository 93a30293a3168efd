"""ResNet18 image encoders, as BeT and Diffusion Policy use them on robomimic.

BeT's original implementation encodes each camera with a torchvision ResNet18; Diffusion
Policy (Chi et al. 2023) replaces its BatchNorm by GroupNorm (16 channels a group) because
BatchNorm's running statistics interact badly with the EMA of the weights, and it replaces
the global average pooling by robomimic's spatial softmax (Finn et al. 2016's keypoints)
"to maintain spatial information" (``pool: spatial_softmax``).  The RepL module takes this
same encoder's average-pooled 512-D output as the FiLM condition of its ConvMixer layers.
No weights are downloaded: the networks start from random initialisation.
"""

from __future__ import annotations

import torch
from torch import nn

RESNET18_FEATURES = 512
POOLS = ("average", "spatial_softmax")


def _group_norm(channels: int) -> nn.GroupNorm:
    return nn.GroupNorm(num_groups=max(1, channels // 16), num_channels=channels)


class SpatialSoftmax(nn.Module):
    """(B, C, H, W) feature maps -> (B, 2K): the expected (x, y) in [-1, 1] of K learned keypoints.

    As robomimic's ``SpatialSoftmax`` (which diffusion_policy's image policies use behind
    ResNet18): a 1x1 convolution to K maps, a softmax over each map's positions, and the
    softmax-weighted mean of the positions' coordinates.  Where a feature fires stays in the
    output, which an average over positions throws away."""

    def __init__(self, in_channels: int, keypoints: int = 32, temperature: float = 1.0):
        super().__init__()
        self.keypoints = nn.Conv2d(int(in_channels), int(keypoints), kernel_size=1)
        self.temperature = float(temperature)
        self.out_features = 2 * int(keypoints)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        maps = self.keypoints(features)
        b, k, h, w = maps.shape
        if h * w == 1:
            # ResNet18 downsamples 32-fold: below ~33 px a side its last map is one position,
            # where every keypoint sits at the same place and the output says nothing.
            raise ValueError("spatial softmax over a 1x1 feature map carries no position; the image is too small")
        ys, xs = torch.meshgrid(
            torch.linspace(-1.0, 1.0, h, device=maps.device, dtype=maps.dtype),
            torch.linspace(-1.0, 1.0, w, device=maps.device, dtype=maps.dtype),
            indexing="ij",
        )
        attention = torch.softmax(maps.reshape(b, k, h * w) / self.temperature, dim=-1)
        x = (attention * xs.reshape(1, 1, -1)).sum(-1)
        y = (attention * ys.reshape(1, 1, -1)).sum(-1)
        return torch.stack([x, y], dim=-1).reshape(b, 2 * k)


class ResNet18Encoder(nn.Module):
    """(B, C, H, W) images in [0, 1] -> (B, out_features): ResNet18 without its classifier.

    ``pool: average`` (torchvision's) gives the 512-D global average; ``spatial_softmax``
    gives ``keypoints`` keypoints' coordinates mapped by a linear layer to ``features``
    (robomimic's VisualCore: 32 keypoints, 64 features).  ``in_channels`` other than 3
    widens the first convolution (chapter 7b's fourth, distance-map channel)."""

    def __init__(
        self, norm: str = "batch", in_channels: int = 3, pool: str = "average", keypoints: int = 32, features: int = 64
    ):
        super().__init__()
        import torchvision

        if norm not in ("batch", "group"):
            raise ValueError(f"ResNet18 norm must be 'batch' or 'group', not {norm!r}")
        if pool not in POOLS:
            raise ValueError(f"ResNet18 pool must be one of {POOLS}, not {pool!r}")
        net = torchvision.models.resnet18(weights=None, norm_layer=_group_norm if norm == "group" else None)
        if int(in_channels) != 3:
            net.conv1 = nn.Conv2d(int(in_channels), 64, kernel_size=7, stride=2, padding=3, bias=False)
        net.fc = nn.Identity()
        if pool == "spatial_softmax":
            keypoint_layer = SpatialSoftmax(RESNET18_FEATURES, keypoints)
            net.avgpool = nn.Sequential(keypoint_layer, nn.Linear(keypoint_layer.out_features, int(features)))
            self.out_features = int(features)
        else:
            self.out_features = RESNET18_FEATURES
        self.net, self.norm, self.pool = net, norm, pool

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.net(images)
