"""The parts of the chapter-6 target-position models (Table 6.1) and the coarse-to-fine CNN.

vq-rec / vq-norec (§6.1, Fig 6.1):

    image (3, 56, 84) -> Image Encoder: conv 20ch 5x5 s2 (pad 2) -> ReLU -> conv 10ch 3x3 s2 (pad 1)
                      -> (10, 14, 21)
                      -> VQ, EMA codebook of 1,024 codes x 10 (chapter 5's VectorQuantizerEMA:
                         straight-through gradients, commitment loss beta * mean(e - sg[q])^2)
    [flattened quantised grid (2,940) ++ z] per frame, 5 frames
                      -> Target Position Decoder: stacked LSTM (1,024, 1,024) -> linear -> 3
    quantised grid    -> Image Decoder: deconv 20ch 3x3 s2 -> ReLU -> deconv 3ch 5x5 s2 -> sigmoid

The paddings are what makes the 56x84 in-palm image give the thesis's 14x21 grid and the
decoder give 56x84 back.

cnn-c2f: the coarse-to-fine baseline of Johns (2021), whose "coarse" network regresses
the pose of the bottleneck (here the grasp point) relative to the camera from the current
wrist-camera image alone, with a plain CNN and fully connected layers: no quantisation,
no reconstruction, no sequence.  The z reading is concatenated before the fully
connected layers by default (`use_z`), so the baseline gets the same proprioception as
the LSTM models and differs only in the representation and the single frame.
"""

from __future__ import annotations

import torch
from torch import nn


class ImageEncoder(nn.Module):
    """Strided convolutions; the first layer 5x5 (pad 2), the rest 3x3 (pad 1), each stride 2."""

    def __init__(self, channels=(20, 10), kernels=(5, 3), stride: int = 2):
        super().__init__()
        layers, c_in = [], 3
        for i, (c, k) in enumerate(zip(channels, kernels)):
            layers.append(nn.Conv2d(c_in, int(c), int(k), stride=int(stride), padding=int(k) // 2))
            if i < len(channels) - 1:  # the last layer feeds the quantiser linearly
                layers.append(nn.ReLU())
            c_in = int(c)
        self.net = nn.Sequential(*layers)
        self.out_channels = c_in

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class ImageDecoder(nn.Module):
    """Transposed convolutions mirroring the encoder, sigmoid output (for the BCE of Eq. 6.2)."""

    def __init__(self, in_channels: int, channels=(20, 3), kernels=(3, 5), stride: int = 2):
        super().__init__()
        layers, c_in = [], int(in_channels)
        for i, (c, k) in enumerate(zip(channels, kernels)):
            k = int(k)
            layers.append(
                nn.ConvTranspose2d(c_in, int(c), k, stride=int(stride), padding=k // 2, output_padding=int(stride) - 1)
            )
            layers.append(nn.ReLU() if i < len(channels) - 1 else nn.Sigmoid())
            c_in = int(c)
        self.net = nn.Sequential(*layers)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return self.net(z)


class TargetPositionDecoder(nn.Module):
    """Stacked LSTMs over the frame sequence; the last step's state -> the 3-D target position.

    One nn.LSTM per layer so that consecutive layers may differ in width.
    """

    def __init__(self, in_features: int, hidden=(1024, 1024), out_features: int = 3):
        super().__init__()
        sizes = [int(in_features)] + [int(h) for h in hidden]
        self.lstms = nn.ModuleList(nn.LSTM(a, b, batch_first=True) for a, b in zip(sizes[:-1], sizes[1:]))
        self.out = nn.Linear(sizes[-1], int(out_features))

    def forward(self, seq: torch.Tensor) -> torch.Tensor:
        h = seq
        for lstm in self.lstms:
            h, _ = lstm(h)
        return self.out(h[:, -1])


class CoarseCNN(nn.Module):
    """cnn-c2f: conv stack (ReLU) -> flatten [++ z] -> FC (ReLU) ... -> 3."""

    def __init__(
        self,
        image_shape,
        channels=(32, 64, 64, 64),
        kernel: int = 3,
        stride: int = 2,
        hidden=(256,),
        use_z: bool = True,
    ):
        super().__init__()
        layers, c_in = [], int(image_shape[0])
        for c in channels:
            layers += [nn.Conv2d(c_in, int(c), int(kernel), stride=int(stride), padding=int(kernel) // 2), nn.ReLU()]
            c_in = int(c)
        self.features = nn.Sequential(*layers)
        with torch.no_grad():
            n = int(self.features(torch.zeros(1, *image_shape)).numel())
        self.feature_dim = n
        self.use_z = bool(use_z)
        sizes = [n + int(self.use_z)] + [int(h) for h in hidden]
        fc = []
        for a, b in zip(sizes[:-1], sizes[1:]):
            fc += [nn.Linear(a, b), nn.ReLU()]
        fc.append(nn.Linear(sizes[-1], 3))
        self.fc = nn.Sequential(*fc)

    def embed(self, x: torch.Tensor) -> torch.Tensor:
        """The flattened conv features: what the regression layers read (Fig 6.10)."""
        return self.features(x).flatten(1)

    def forward(self, x: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        h = self.embed(x)
        if self.use_z:
            h = torch.cat([h, z.reshape(-1, 1)], dim=1)
        return self.fc(h)
