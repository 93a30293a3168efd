"""The deployment runner's speed: one plan at batch 1 through onnxruntime (what a robot
controller runs) beside the eager PyTorch policy, at the thesis's sizes, for every
chapter-5 variant (a diffusion policy's plan is the runner's whole DDIM loop over the
exported denoiser) and chapter 6's vq-rec (the graph; the servo law is arithmetic)."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

DDIM_STEPS = 16  # config.yaml's ch5.eval.num_inference_steps: the denoising steps a plan runs


def _onnx_plan(adapter, policy, threads: int):
    """A zero-argument callable running one plan of ``policy`` through onnxruntime, as the
    runner does (``runner.ddim_sample`` for a diffusion policy)."""
    import onnxruntime as ort

    from reap.bundle.export import export_onnx
    from reap.bundle.runner import ddim_sample, run_denoiser

    graphs, sessions = adapter.graphs(policy), {}
    options = ort.SessionOptions()
    options.intra_op_num_threads, options.inter_op_num_threads = int(threads), 1
    with tempfile.TemporaryDirectory() as tmp:
        for g in graphs:
            path = Path(tmp) / f"{g.stem}.onnx"
            export_onnx(g.module, g.example, path, g.input_names, g.output_names, g.dynamic_axes)
            sessions[g.stem] = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    feed = {name: tensor.numpy() for name, tensor in zip(graphs[0].input_names, graphs[0].example, strict=True)}
    if "denoiser" not in sessions:
        return lambda: sessions["policy"].run(None, feed)
    sampler = adapter.spec(policy)["sampler"]
    noise = np.random.default_rng(0).standard_normal((1, *sampler["chunk_shape"])).astype(np.float32)

    def denoise(x, t, cond):
        return run_denoiser(sessions["denoiser"], x, t, cond)

    return lambda: ddim_sample(denoise, sessions["policy"].run(None, feed)[0], noise, sampler)


def runner_figures(seconds: float, threads: int) -> dict:
    import torch

    from reap.bundle.adapters.ch5 import Ch5Adapter
    from reap.bundle.adapters.ch6 import Ch6Adapter
    from reap.ch5.evaluate import set_inference_steps
    from reap.ch5.models import DEFAULT_VARIANTS, build_policy, variant_spec
    from reap.ch6.models import build_model
    from reap.ch6.models import variant_spec as ch6_variant_spec
    from reap.core.benchmark import latency_ms

    figures = {}
    rng = np.random.default_rng(0)
    cases = [(Ch6Adapter(), "ch6_vq-rec", build_model(ch6_variant_spec("vq-rec")).eval())]
    for name in DEFAULT_VARIANTS:
        policy = build_policy(variant_spec(name), fit_actions=rng.normal(size=(256, 5)).astype(np.float32)).eval()
        set_inference_steps(policy, DDIM_STEPS)
        cases.append((Ch5Adapter(), name, policy))
    for adapter, name, policy in cases:
        plan = _onnx_plan(adapter, policy, threads)
        figures[f"bundle_{name}_onnxruntime_ms_batch1"] = latency_ms(plan, seconds, warmup=3)["median"]
        with torch.inference_mode():
            figures[f"bundle_{name}_eager_ms_batch1"] = adapter.eager_latency_ms(policy)
    return figures


CASES = (runner_figures,)
