"""Table 5.1 says where its inference times were measured from the evaluations' own ``device``."""

import json

import numpy as np

from reap.ch5.analysis import make_table

MOCKUPS = [1, 2, 3, 4, 5]


def _eval(d, variant, seed, **extra):
    successes = [1, 0, 1, 0, 1]
    rec = {
        "chapter": "ch5", "variant": variant, "seed": seed, "eval_seed": 9, "successes": successes,
        "mockup_ids": MOCKUPS, "success_rate": float(np.mean(successes)), "threads": 1,
        "parameters": {"total": 10, "trainable": 10}, "inference_ms_batch1": 2.0, "inference_ms_per_step": 2.0,
        "num_inference_steps": None, "encoder_pretrained": "n/a", "tags": {}, **extra,
    }  # fmt: skip
    path = d / variant / f"seed{seed}" / "eval.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(rec))
    return str(path)


def _inference_note(tmp_path, evals) -> str:
    make_table(evals, tmp_path / "t.csv", tmp_path / "t.md")
    return next(line for line in (tmp_path / "t.md").read_text().splitlines() if "Inference: median" in line)


def test_the_inference_note_names_the_recorded_device(tmp_path):
    gpu = "cuda (NVIDIA H100 80GB HBM3)"
    note = _inference_note(tmp_path, [_eval(tmp_path, "ConvDense", s, device=gpu) for s in (0, 1)])
    assert "on the GPU NVIDIA H100 80GB HBM3 with 1 torch thread(s)" in note and "CPU with" not in note
    note = _inference_note(tmp_path / "cpu", [_eval(tmp_path / "cpu", "ConvDense", 0, device="cpu")])
    assert "on the evaluating machine's CPU with 1 torch thread(s)" in note


def test_rows_timed_on_different_devices_are_named_by_row(tmp_path):
    evals = [
        _eval(tmp_path, "ConvDense", 0, device="cpu"),
        _eval(tmp_path, "ConvDP", 0, device="cuda (NVIDIA H100 80GB HBM3)"),
        _eval(tmp_path, "ConvBeT", 0),  # recorded before evaluations recorded their device
    ]
    note = _inference_note(tmp_path, evals)
    assert "the evaluating machine's CPU (ConvDense)" in note and "the GPU NVIDIA H100 80GB HBM3 (ConvDP)" in note
    assert "a device the evaluation did not record (ConvBeT)" in note
