"""The width of the ResNet18 encoders (reap.core.nn.resnet): the CPU profiles' narrow ResNet18."""

import pytest
import torch
import torchvision

from reap.core.nn.repl import RePLModule
from reap.core.nn.resnet import ResNet18Encoder, resnet18

pytestmark = pytest.mark.numerics


def test_width_64_is_torchvisions_resnet18_weight_for_weight():
    torch.manual_seed(3)
    ours = resnet18(64).state_dict()
    torch.manual_seed(3)
    theirs = torchvision.models.resnet18(weights=None).state_dict()
    assert ours.keys() == theirs.keys()
    assert all(torch.equal(ours[k], theirs[k]) for k in ours)  # exact: width 64 builds torchvision's own model


def test_a_narrow_resnet18_keeps_the_depth_and_strides_with_fewer_channels():
    wide, narrow = resnet18(64), resnet18(16)
    convs = lambda net: [m for m in net.modules() if isinstance(m, torch.nn.Conv2d)]  # noqa: E731
    assert [(c.kernel_size, c.stride) for c in convs(narrow)] == [(c.kernel_size, c.stride) for c in convs(wide)]
    assert [c.out_channels * 4 for c in convs(narrow)] == [c.out_channels for c in convs(wide)]
    encoder = ResNet18Encoder(norm="group", in_channels=4, width=16).eval()
    assert encoder.out_features == 128
    with torch.no_grad():
        assert encoder(torch.rand(2, 4, 56, 84)).shape == (2, 128)
    keypoints = ResNet18Encoder(norm="group", pool="spatial_softmax", width=32)
    assert keypoints.net.avgpool[0].keypoints.in_channels == 256


def test_repl_conditions_on_a_narrow_resnet18():
    repl = RePLModule(image_size=(56, 84), slots=3, resnet_norm="group", resnet_width=16).eval()
    assert repl.condition.out_features == 128
    with torch.no_grad():
        assert repl(torch.rand(2, 3, 56, 84)).shape[0] == 2


@pytest.mark.parametrize("width", [0, 8, 40])
def test_a_width_groupnorm_cannot_split_is_refused(width):
    with pytest.raises(ValueError, match="multiple of 16"):
        resnet18(width)
