"""ResNet18 image encoders, as BeT and Diffusion Policy use them on robomimic.

BeT's original implementation encodes each camera with a torchvision ResNet18; Diffusion
Policy (Chi et al. 2023) replaces its BatchNorm by GroupNorm (16 channels a group) because
BatchNorm's running statistics interact badly with the EMA of the weights.  The RepL module
takes this same encoder's 512-D output as the FiLM condition of its ConvMixer layers.
No weights are downloaded: the networks start from random initialisation.
"""

from __future__ import annotations

import torch
from torch import nn

RESNET18_FEATURES = 512


def _group_norm(channels: int) -> nn.GroupNorm:
    return nn.GroupNorm(num_groups=max(1, channels // 16), num_channels=channels)


class ResNet18Encoder(nn.Module):
    """(B, C, H, W) images in [0, 1] -> (B, 512): ResNet18 without its classifier, global-average pooled.

    ``in_channels`` other than 3 widens the first convolution (chapter 7b's fourth,
    distance-map channel)."""

    def __init__(self, norm: str = "batch", in_channels: int = 3):
        super().__init__()
        import torchvision

        if norm not in ("batch", "group"):
            raise ValueError(f"ResNet18 norm must be 'batch' or 'group', not {norm!r}")
        net = torchvision.models.resnet18(weights=None, norm_layer=_group_norm if norm == "group" else None)
        if int(in_channels) != 3:
            net.conv1 = nn.Conv2d(int(in_channels), 64, kernel_size=7, stride=2, padding=3, bias=False)
        net.fc = nn.Identity()
        self.net, self.norm = net, norm
        self.out_features = RESNET18_FEATURES

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.net(images)
