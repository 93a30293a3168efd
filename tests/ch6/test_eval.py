"""Chapter 6 end to end through the CLI: spiral -> train -> evaluate -> Table 6.2 and Figs 6.8-6.10."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from reap.ch6.evaluate import _windows, offline_predictions
from reap.cli import main

pytestmark = pytest.mark.usefixtures("one_torch_thread")
TINY_VQ = json.dumps(
    {"model": {"decoder": {"hidden": [16]}, "vq": {"codebook_size": 16}}, "train": {"epochs": 1, "batch_size": 8}}
)
TINY_CNN = json.dumps({"model": {"cnn": {"channels": [8, 8], "hidden": [16]}}, "train": {"epochs": 1}})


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


def test_end_to_end_cli(tmp_path, mlflow_uri, capsys):
    d = tmp_path
    main(["ch6-spiral", "--seed", "0", "--indices", "0", "--pairs", "24", "--out", str(d / "s.hdf5")])
    main(["ch6-expert-demo", "--seed", "3", "--out", str(d / "demo.hdf5")])
    main(["ch6-detection-data", "--seed", "1", "--images", "8", "--out", str(d / "det.hdf5")])
    for variant, spec in (("vq-rec", TINY_VQ), ("vq-norec", TINY_VQ), ("cnn-c2f", TINY_CNN)):
        main(
            [
                "ch6-train",
                "--variant",
                variant,
                "--spec",
                spec,
                "--data",
                str(d / "s.hdf5"),
                "--seed",
                "0",
                "--out-dir",
                str(d / variant),
            ]
        )
    main(
        [
            "ch6-train-detector",
            "--spec",
            json.dumps({"train": {"epochs": 1, "batch_size": 4}}),
            "--data",
            str(d / "det.hdf5"),
            "--seed",
            "0",
            "--out-dir",
            str(d / "yolo-vs"),
        ]
    )
    evals = []
    for variant in ("yolo-vs", "cnn-c2f", "vq-norec", "vq-rec"):
        v = d / variant
        main(
            [
                "ch6-evaluate",
                "--variant",
                variant,
                "--model",
                str(v / "model.pt"),
                "--demo",
                str(d / "demo.hdf5"),
                "--trials",
                "2",
                "--eval-seed",
                "7",
                "--seed",
                "0",
                "--out",
                str(v / "eval.json"),
                "--trace",
                str(v / "trace.npz"),
                "--offline",
                str(v / "offline.npz"),
                "--embeddings",
                str(v / "emb.npz"),
                "--visited",
                str(v / "visited.npz"),
                "--max-servo-seconds",
                "1.0",
            ]
        )
        visited = np.load(v / "visited.npz")
        assert list(visited["trial_index"]) == [0, 1] and visited["prediction"].shape == visited["target_rel"].shape
        assert len(visited["step"]) == len(visited["tcp"]) and visited["step"][0] == 0
        evals.append(str(v / "eval.json"))
        r = json.loads((v / "eval.json").read_text())
        assert r["trials"] == 2 and r["cluster_sizes"] == [2, 3]
        assert sum(r["causes"].values()) == 2 - sum(r["successes"])
        assert r["inference_ms_batch1"] > 0 and r["parameters"]["total"] > 0
    err = capsys.readouterr().err
    assert err.count("ch6-evaluate ") == 4 and "ch6-train-detector seed 0: held-out AP@0.5" in err
    # The same trials for every approach: same clusters.
    sizes = {tuple(json.loads(open(p).read())["cluster_sizes"]) for p in evals}
    assert sizes == {(2, 3)}
    emb = np.load(d / "vq-rec" / "emb.npz")
    assert emb["embeddings"].shape[1] == 14 * 21 * 10 and str(emb["variant"]) == "vq-rec"
    main(
        [
            "ch6-table",
            "--evals",
            *evals,
            "--out-csv",
            str(d / "t.csv"),
            "--out-md",
            str(d / "t.md"),
            "--out-causes",
            str(d / "c.csv"),
        ]
    )
    md = (d / "t.md").read_text()
    for variant, thesis in (("yolo-vs", "0.78"), ("cnn-c2f", "0.84"), ("vq-norec", "0.90"), ("vq-rec", "1.00")):
        assert f"| {variant} |" in md and thesis in md
    for variant, flags in (
        ("yolo-vs", "N/A | N/A"),
        ("cnn-c2f", "No | No"),
        ("vq-norec", "Yes | No"),
        ("vq-rec", "Yes | Yes"),
    ):
        assert f"| {variant} | {flags} |" in md, variant
    csv_rows = (d / "t.csv").read_text().splitlines()
    assert len(csv_rows) == 5 and csv_rows[0].startswith("approach,")
    main(
        [
            "ch6-figures",
            "--offline",
            *[str(d / v / "offline.npz") for v in ("cnn-c2f", "vq-norec", "vq-rec")],
            "--agent-trace",
            str(d / "vq-rec" / "trace.npz"),
            "--embeddings",
            *[str(d / v / "emb.npz") for v in ("cnn-c2f", "vq-norec", "vq-rec")],
            "--out-dir",
            str(d / "figs"),
        ]
    )
    for name in ("fig_6_8", "fig_6_9", "fig_6_10"):
        for ext in ("png", "pdf"):
            assert (d / "figs" / f"{name}.{ext}").stat().st_size > 1000
    diagnoses = []
    for variant in ("cnn-c2f", "vq-norec", "vq-rec"):
        v = d / variant
        out = v / "diagnosis.json"
        main(["ch6-diagnose", "--model", str(v / "model.pt"), "--visited", str(v / "visited.npz"),
              "--data", str(d / "s.hdf5"), "--out", str(out)])  # fmt: skip
        rec = json.loads(out.read_text())
        assert rec["variant"] == variant and rec["offline"]["n_windows"] > 0
        assert sum(b["n"] for b in rec["offline"]["descending"]) == rec["offline"]["n_windows"]
        assert math.isfinite(rec["offline"]["reliance"]["z_reading_mm_per_10mm"])
        assert [t["index"] for t in rec["closed_loop"]["trials"]] == [0, 1]
        diagnoses.append(str(out))
    main(["ch6-diagnosis-figure", "--diagnoses", *diagnoses, "--out-png", str(d / "diag.png"),
          "--out-pdf", str(d / "diag.pdf")])  # fmt: skip
    assert (d / "diag.png").stat().st_size > 1000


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
