"""Chapter 6's evaluation and Table 6.2 (the commands end to end: the smoke DAG, tests/workflow)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from reap.ch6.evaluate import _windows, offline_predictions

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_offline_windows_pad_with_the_first_step():
    np.testing.assert_array_equal(_windows(3, 5), [[0, 0, 0, 0, 0], [0, 0, 0, 0, 1], [0, 0, 0, 1, 2]])


def test_offline_predictions_feed_the_demo_history():
    seen = []

    def predictor(images, z):
        seen.append(z.copy())
        return np.array([0.0, 0.0, float(z[-1])])

    demo = {
        "obs": {"rgb": np.zeros((4, 56, 84, 3), np.uint8), "z": np.array([0.1, 0.2, 0.3, 0.4], np.float32)},
        "targets": np.zeros((4, 3)),
        "phase": np.array(["servo"] * 4),
        "servo_steps": 4,
        "control_hz": 15.0,
    }
    out = offline_predictions(predictor, demo, history=2)
    np.testing.assert_allclose(out["prediction"][:, 2], [0.1, 0.2, 0.3, 0.4], rtol=1e-6)
    np.testing.assert_allclose(seen[1], [0.1, 0.2], rtol=1e-6)


def test_table_statistics(tmp_path):
    from reap.ch6.analysis import make_table

    paths = []
    for seed, hits in enumerate(([1, 1, 0, 1], [1, 0, 0, 1])):
        trials = [
            {
                "index": i,
                "n_mushrooms": 2 + i,
                "success": bool(h),
                "stopped": True,
                "servo_steps": 3,
                "servo_seconds": 0.2,
                "xy_error": 0.002,
                "z_error": 0.0 if h else 0.006,
                "cause": None if h else "z",
                "outrooted": bool(h),
            }
            for i, h in enumerate(hits)
        ]
        rec = {
            "variant": "vq-rec",
            "seed": seed,
            "eval_seed": 7,
            "successes": hits,
            "trial_results": trials,
            "inference_ms_batch1": 1.0,
            "parameters": {"total": 10},
            # a vq-rec trained without reconstruction: the columns follow the model, not the thesis
            "architecture": {"kind": "vq", "vq": True, "reconstruction": False},
        }
        paths.append(tmp_path / f"e{seed}.json")
        paths[-1].write_text(json.dumps(rec))
    rows, causes = make_table(paths, tmp_path / "t.csv", tmp_path / "t.md", tmp_path / "c.csv")
    assert rows[0]["success_mean"] == pytest.approx(0.625)
    assert rows[0]["success_std"] == pytest.approx(np.std([0.75, 0.5], ddof=1))
    assert (
        rows[0]["trials_total"] == 8 and rows[0]["failures_z"] == 3 and rows[0]["difference"] == pytest.approx(-0.375)
    )
    assert rows[0]["ci95_low"] < 0.625 < rows[0]["ci95_high"]
    assert causes[0]["share_z"] == 1.0 and causes[0]["failed_too_high"] == 3
    assert math.isclose(rows[0]["success_n4"], 0.0)
    assert (rows[0]["vq"], rows[0]["reconstruction"]) == ("Yes", "No")


def _eval_record(variant: str, seed: int, hits, kind: str = "vq") -> dict:
    trials = [
        {"index": i, "n_mushrooms": 2 + i % 4, "success": bool(h), "stopped": True, "servo_steps": 3,
         "servo_seconds": 0.2, "xy_error": 0.002, "z_error": 0.0 if h else -0.006, "cause": None if h else "z",
         "outrooted": bool(h)}
        for i, h in enumerate(hits)
    ]  # fmt: skip
    return {
        "variant": variant,
        "seed": seed,
        "eval_seed": 7,
        "successes": list(hits),
        "trial_results": trials,
        "parameters": {"total": 10 if kind != "baseline" else 0},
        "architecture": {"kind": kind, "vq": kind == "vq", "reconstruction": False},
    }


def test_every_approach_is_paired_with_straight_down_on_its_scenes(tmp_path):
    from reap.ch6.analysis import make_table, versus_baseline

    baseline = [1, 0] * 6  # picks half of 12 scenes
    learned = {s: [1] * 12 for s in range(3)}  # every scene, every seed
    records = [_eval_record("vq-rec", s, hits) for s, hits in learned.items()]
    records.append(_eval_record("straight-down", 0, baseline, kind="baseline"))
    paths = []
    for i, rec in enumerate(records):
        paths.append(tmp_path / f"e{i}.json")
        paths[-1].write_text(json.dumps(rec))
    rows, _ = make_table(paths, tmp_path / "t.csv", tmp_path / "t.md")
    row = next(r for r in rows if r["approach"] == "vq-rec")
    # The deterministic baseline's one evaluation stands for every seed: 6 scenes differ, all one way.
    assert row["vs_straight-down_difference"] == pytest.approx(0.5)
    assert row["vs_straight-down_p_value"] == pytest.approx(2 / 2**6)
    assert row["vs_straight-down_verdict"] == "holds"
    assert next(r for r in rows if r["approach"] == "straight-down")["vs_straight-down_verdict"] is None
    assert "**Against straight-down**" in (tmp_path / "t.md").read_text()
    # Five differing scenes cannot reach p < 0.05, whatever the seeds say.
    few = versus_baseline(records[:3][:1], [_eval_record("straight-down", 0, [1, 0] * 5 + [1, 1], "baseline")])
    assert few["verdict"] == "unresolved" and few["informative_scenes"] == 5
