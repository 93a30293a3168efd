"""The keypoint pooling of Diffusion Policy's ResNet18 encoder (reap.core.nn.resnet)."""

import pytest
import torch

from reap.core.nn.resnet import ResNet18Encoder, SpatialSoftmax

pytestmark = pytest.mark.numerics


def test_a_keypoint_lands_where_its_feature_fires():
    pool = SpatialSoftmax(in_channels=1, keypoints=1, temperature=0.01)
    with torch.no_grad():
        pool.keypoints.weight.fill_(1.0)
        pool.keypoints.bias.zero_()
    features = torch.zeros(2, 1, 3, 5)
    features[0, 0, 0, 4] = 1.0  # top right
    features[1, 0, 2, 0] = 1.0  # bottom left
    xy = pool(features)
    assert xy.shape == (2, 2)
    assert torch.allclose(xy[0], torch.tensor([1.0, -1.0]), atol=1e-3)
    assert torch.allclose(xy[1], torch.tensor([-1.0, 1.0]), atol=1e-3)


def test_the_encoder_keeps_where_the_goal_is_drawn():
    """Average pooling over a shifted image barely moves; the keypoints follow the shift."""
    torch.manual_seed(0)
    image = torch.zeros(1, 3, 56, 84)
    image[..., 20:30, 10:20] = 1.0
    shifted = torch.roll(image, shifts=50, dims=-1)
    encoder = ResNet18Encoder(norm="group", pool="spatial_softmax").eval()
    assert encoder.out_features == 64
    with torch.no_grad():
        keypoints = encoder.net.avgpool[0]
        body = torch.nn.Sequential(*list(encoder.net.children())[:-2])
        a, b = keypoints(body(image)), keypoints(body(shifted))
    x_a, x_b = a.view(-1, 2)[:, 0], b.view(-1, 2)[:, 0]
    assert (x_b - x_a).mean() > 0.0  # the keypoints moved right with the square


def test_pool_names_and_tiny_maps_are_refused():
    with pytest.raises(ValueError, match="pool must be one of"):
        ResNet18Encoder(pool="max")
    encoder = ResNet18Encoder(norm="group", pool="spatial_softmax")
    with pytest.raises(ValueError, match="1x1 feature map"):
        encoder(torch.zeros(1, 3, 32, 32))
    assert ResNet18Encoder(norm="group")(torch.zeros(1, 3, 32, 32)).shape == (1, 512)
