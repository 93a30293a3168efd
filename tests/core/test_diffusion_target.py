"""Diffusion Policy's denoising target and clip: what the head regresses for each
prediction type, that the reverse process of a perfect denoiser returns the recorded chunk
(beyond 4 standard deviations too: the clip comes from the training actions), and that the
bundle runner's numpy DDIM loop is diffusers' for every target."""

import math

import numpy as np
import pytest
import torch

from reap.bundle.runner import ddim_sample
from reap.core.nn.diffusion_settings import PREDICTION_TYPES, setting_errors
from reap.core.nn.heads.diffusion import DiffusionHead

pytestmark = pytest.mark.numerics

SMALL = dict(obs_feature_dim=8, down_dims=(16, 32), step_embed_dim=16, n_groups=4, num_train_timesteps=100)


def _head(prediction_type="epsilon", **kw):
    torch.manual_seed(0)
    return DiffusionHead(6, 5, prediction_type=prediction_type, **{**SMALL, **kw}).eval()


def _oracle(head, chunk):
    """The denoiser that knows the clean chunk: its output for any noisy x at any t, per target."""
    sched = head.scheduler

    def out(x, t):
        a = sched.alphas_cumprod[int(t)]
        eps = (x - a.sqrt() * chunk) / (1 - a).sqrt()
        if head.prediction_type == "epsilon":
            return eps
        if head.prediction_type == "sample":
            return chunk.expand_as(x)
        return a.sqrt() * eps - (1 - a).sqrt() * chunk

    return out


@pytest.mark.parametrize("prediction_type", PREDICTION_TYPES)
def test_the_training_target_is_the_one_the_sampler_inverts(prediction_type):
    head = _head(prediction_type)
    chunk, noise = torch.randn(3, 16, 5), torch.randn(3, 16, 5)
    t = torch.tensor([5, 50, 95])
    noisy = head.scheduler.add_noise(chunk, noise, t)
    target = head.training_target(chunk, noise, t)
    for i in range(3):
        oracle = _oracle(head, chunk[i : i + 1])
        torch.testing.assert_close(target[i], oracle(noisy[i : i + 1], t[i])[0], atol=1e-4, rtol=1e-4)


@pytest.mark.parametrize("prediction_type", PREDICTION_TYPES)
def test_a_perfect_denoiser_returns_the_recorded_chunk_beyond_four_standard_deviations(prediction_type):
    head = _head(prediction_type)
    chunk = torch.randn(1, 16, 5)
    chunk[0, :, 0] = 6.7  # chapter 5's approach velocity, in standard deviations
    head.fit_actions(chunk.reshape(-1, 5))
    assert head.clip_range == pytest.approx(6.7)
    oracle = _oracle(head, chunk)
    sampler = head.sampler
    sampler.set_timesteps(16)
    x = torch.randn(1, 16, 5, generator=torch.Generator().manual_seed(0))
    for t in sampler.timesteps:
        x = sampler.step(oracle(x, t), t, x).prev_sample
    torch.testing.assert_close(x, chunk, atol=1e-3, rtol=1e-3)


def test_the_clip_range_is_the_data_s_and_a_checkpoint_keeps_it():
    head = _head()
    assert head.clip_range is None  # before fit_actions: nothing is cut
    head.fit_actions(np.array([[0.5, -7.25, 1.0]]))
    assert head.clip_range == pytest.approx(7.25)
    assert head.sampler.config.clip_sample and head.sampler.config.clip_sample_range == pytest.approx(7.25)
    fresh = _head()
    fresh.load_state_dict(head.state_dict())
    assert fresh.sampler.config.clip_sample_range == pytest.approx(7.25)
    assert _head(clip_sample_range=2.5).clip_range == 2.5
    assert _head(clip_sample_range=None).sampler.config.clip_sample is False
    assert math.isinf(float(_head().action_bound))


def test_bad_diffusion_settings_are_named():
    errors = setting_errors({"prediction_type": "noise", "sampler": "euler", "clip_sample_range": -1})
    assert [e.split(":")[0] for e in errors] == ["prediction_type", "sampler", "clip_sample_range"]
    assert setting_errors({"prediction_type": "sample", "clip_sample_range": "data"}) == []
    with pytest.raises(ValueError, match="prediction_type"):
        _head("x0")


@pytest.mark.parametrize("prediction_type", PREDICTION_TYPES)
def test_the_runners_ddim_loop_is_diffusers(prediction_type):
    """numpy's reverse process over a fixed network equals DDIMScheduler.step's, clip included."""
    from reap.bundle.adapters.ch5 import ddim_constants

    head = _head(prediction_type, num_inference_steps=8)
    head.fit_actions(torch.randn(64, 5) * 1.5)
    weights = torch.randn(5, 5, generator=torch.Generator().manual_seed(3))

    def net(x, t):  # any smooth function of the chunk and the step
        return torch.tanh(x @ weights) * (1 + int(t) / 100)

    noise = torch.randn(1, 16, 5, generator=torch.Generator().manual_seed(1))
    x = noise.clone()
    sampler = head.sampler
    sampler.set_timesteps(8)
    for t in sampler.timesteps:
        x = sampler.step(net(x, t), t, x).prev_sample
    constants = ddim_constants(head)
    assert constants["prediction"] == prediction_type
    ours = ddim_sample(lambda x, t, c: net(torch.from_numpy(x), t).numpy(), None, noise.numpy(), constants)
    np.testing.assert_allclose(ours, x.numpy(), atol=1e-5, rtol=1e-5)
