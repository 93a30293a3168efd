"""The deployment runner's speed: one plan at batch 1 through onnxruntime (what a robot
controller runs) beside the eager PyTorch policy, for every bundled (dense-head) chapter-5
variant at the thesis's sizes."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np


def runner_figures(seconds: float, threads: int) -> dict:
    import onnxruntime as ort
    import torch

    from reap.bundle.adapters.ch5 import Ch5Adapter
    from reap.bundle.export import export_onnx
    from reap.ch5.models import DEFAULT_VARIANTS, build_policy, inference_latency_ms, variant_spec
    from reap.core.benchmark import latency_ms

    figures = {}
    rng = np.random.default_rng(0)
    for name in DEFAULT_VARIANTS:
        spec = variant_spec(name)
        if spec["head"]["type"] != "dense":
            continue
        policy = build_policy(spec, fit_actions=rng.normal(size=(256, 5)).astype(np.float32)).eval()
        adapter = Ch5Adapter()
        example = adapter.example_inputs(policy)
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "policy.onnx"
            export_onnx(adapter.graph(policy), example, path, adapter.input_names)
            options = ort.SessionOptions()
            options.intra_op_num_threads, options.inter_op_num_threads = int(threads), 1
            session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
        inputs = {"frames": example[0].numpy(), "proprio": example[1].numpy()}
        timing = latency_ms(lambda s=session, x=inputs: s.run(["actions"], x), seconds, warmup=5)
        figures[f"bundle_{name}_onnxruntime_ms_batch1"] = timing["median"]
        with torch.inference_mode():
            figures[f"bundle_{name}_eager_ms_batch1"] = inference_latency_ms(policy, repeats=20)
    return figures


CASES = (runner_figures,)
