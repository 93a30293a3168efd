"""ResNet18 image encoders, as BeT and Diffusion Policy use them on robomimic.

BeT's original implementation encodes each camera with a torchvision ResNet18; Diffusion
Policy (Chi et al. 2023) replaces its BatchNorm by GroupNorm (16 channels a group) because
BatchNorm's running statistics interact badly with the EMA of the weights, and it replaces
the global average pooling by robomimic's spatial softmax (Finn et al. 2016's keypoints)
"to maintain spatial information" (``pool: spatial_softmax``).  The RepL module takes this
same encoder's average-pooled output (512-D at width 64) as the FiLM condition of its ConvMixer layers.
No weights are downloaded: the networks start from random initialisation.

``width`` is the first stage's channel count (torchvision's ResNet18: 64; the stages have
``width``, 2, 4 and 8 times ``width`` channels).  The CPU profiles narrow it, as the thesis
ran "a version of DiffusionPolicy-C with fewer neurons per layer" (chapter 7): the depth, the
strides and the blocks stay ResNet18's, so a narrow encoder is the same network with
fewer channels, and ``width: 64`` builds torchvision's ``resnet18`` weight for weight.
"""

from __future__ import annotations

import torch
from torch import nn

RESNET18_WIDTH = 64
POOLS = ("average", "spatial_softmax")


def _group_norm(channels: int) -> nn.GroupNorm:
    return nn.GroupNorm(num_groups=max(1, channels // 16), num_channels=channels)


def resnet18(width: int = RESNET18_WIDTH, norm_layer=None) -> nn.Module:
    """torchvision's ResNet18 (random weights) with ``width`` channels in its first stage.

    ``width: 64`` is ``torchvision.models.resnet18`` itself, so existing runs keep their
    weights.  Other widths are built by torchvision's own ``ResNet`` machinery
    (``_make_layer``, ``BasicBlock``, its initialisation) with only the stage widths scaled."""
    from torchvision.models.resnet import BasicBlock, ResNet

    width = int(width)
    if width < 16 or width % 16:
        raise ValueError(f"ResNet18 width must be a positive multiple of 16 (GroupNorm's group), not {width}")
    if width == RESNET18_WIDTH:
        import torchvision

        return torchvision.models.resnet18(weights=None, norm_layer=norm_layer)

    class NarrowResNet18(ResNet):
        def __init__(self):
            nn.Module.__init__(self)
            self._norm_layer = norm_layer or nn.BatchNorm2d
            self.inplanes, self.dilation, self.groups, self.base_width = width, 1, 1, 64
            self.conv1 = nn.Conv2d(3, width, kernel_size=7, stride=2, padding=3, bias=False)
            self.bn1 = self._norm_layer(width)
            self.relu = nn.ReLU(inplace=True)
            self.maxpool = nn.MaxPool2d(kernel_size=3, stride=2, padding=1)
            self.layer1 = self._make_layer(BasicBlock, width, 2)
            self.layer2 = self._make_layer(BasicBlock, 2 * width, 2, stride=2)
            self.layer3 = self._make_layer(BasicBlock, 4 * width, 2, stride=2)
            self.layer4 = self._make_layer(BasicBlock, 8 * width, 2, stride=2)
            self.avgpool = nn.AdaptiveAvgPool2d((1, 1))
            self.fc = nn.Identity()
            for m in self.modules():  # torchvision's initialisation
                if isinstance(m, nn.Conv2d):
                    nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
                elif isinstance(m, (nn.BatchNorm2d, nn.GroupNorm)):
                    nn.init.constant_(m.weight, 1)
                    nn.init.constant_(m.bias, 0)

    return NarrowResNet18()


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

    ``pool: average`` (torchvision's) gives the global average (512-D at ``width: 64``); ``spatial_softmax``
    gives ``keypoints`` keypoints' coordinates mapped by a linear layer to ``features``
    (robomimic's VisualCore: 32 keypoints, 64 features).  ``in_channels`` other than 3
    widens the first convolution (chapter 7b's fourth, distance-map channel)."""

    def __init__(
        self,
        norm: str = "batch",
        in_channels: int = 3,
        pool: str = "average",
        keypoints: int = 32,
        features: int = 64,
        width: int = RESNET18_WIDTH,
    ):
        super().__init__()
        if norm not in ("batch", "group"):
            raise ValueError(f"ResNet18 norm must be 'batch' or 'group', not {norm!r}")
        if pool not in POOLS:
            raise ValueError(f"ResNet18 pool must be one of {POOLS}, not {pool!r}")
        net = resnet18(width, norm_layer=_group_norm if norm == "group" else None)
        if int(in_channels) != 3:
            net.conv1 = nn.Conv2d(int(in_channels), int(width), kernel_size=7, stride=2, padding=3, bias=False)
        net.fc = nn.Identity()
        map_channels = 8 * int(width)
        if pool == "spatial_softmax":
            keypoint_layer = SpatialSoftmax(map_channels, keypoints)
            net.avgpool = nn.Sequential(keypoint_layer, nn.Linear(keypoint_layer.out_features, int(features)))
            self.out_features = int(features)
        else:
            self.out_features = map_channels
        self.net, self.norm, self.pool, self.width = net, norm, pool, int(width)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.net(images)
