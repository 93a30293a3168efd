"""Chapter 6's failure causes, read against the grasp envelope measured in the same run."""

from __future__ import annotations

import json

import numpy as np
import pytest

from reap.ch6.causes import (
    PROVISIONAL,
    FailureTolerances,
    classify_failure,
    load_tolerances,
    relabel_causes,
    tolerances_from_envelope,
)
from reap.ch6.envelope import envelope_record

# As the default profile measured it: x-y holds to 16 mm, z to +4 mm above and -6 mm below.
MEASURED = {
    "threshold": 0.5,
    "xy_mm": 16.0,
    "z_above_mm": 4.0,
    "z_below_mm": 6.0,
    "grid_limits_mm": {"dxy": 20.0, "z_above": 8.0, "z_below": 12.0},
}
ENVELOPE = FailureTolerances(0.016, 0.004, 0.006, "grasp envelope (test)")


def test_tolerances_come_from_the_envelope_record():
    tol = tolerances_from_envelope({"tolerances": MEASURED}, "results/ch6/envelope.json")
    assert (tol.xy, tol.z_above, tol.z_below) == pytest.approx((0.016, 0.004, 0.006))
    assert "results/ch6/envelope.json" in tol.source and "50%" in tol.source
    assert "lower bound" not in tol.source and not tol.provisional
    assert tol.as_record() == {"xy_mm": 16.0, "z_above_mm": 4.0, "z_below_mm": 6.0, "source": tol.source}
    assert tol.describe() == "x–y beyond 16 mm, z more than 4 mm too high or 6 mm too low"
    assert PROVISIONAL.provisional


def test_a_reach_at_the_grid_edge_is_the_grid_limit_and_a_lower_bound():
    tol = tolerances_from_envelope({"tolerances": {**MEASURED, "xy_mm": 20.0}}, "env.json")
    assert tol.xy == pytest.approx(0.020)
    assert "x-y held to the grid's edge, 20 mm: a lower bound" in tol.source
    assert "z above" not in tol.source and "z below" not in tol.source


def test_an_envelope_that_holds_nowhere_is_an_error_naming_the_file():
    holds_nowhere = {**MEASURED, "xy_mm": None, "z_above_mm": None, "z_below_mm": None}
    with pytest.raises(ValueError, match=r"results/ch6/envelope\.json: .*not even at the ideal grasp"):
        tolerances_from_envelope({"tolerances": holds_nowhere}, "results/ch6/envelope.json")
    with pytest.raises(ValueError, match="not a grasp-envelope record"):
        tolerances_from_envelope({"dxy_mm": [0.0]}, "other.json")


def test_tolerances_read_from_an_envelope_json_the_pipeline_writes(tmp_path):
    dxy, dz = np.array([0.0, 8.0, 16.0]), np.array([-6.0, -3.0, 0.0, 3.0, 6.0])
    rate = np.array(
        [
            [0.0, 0.0, 0.0],  # -6: fails
            [1.0, 1.0, 0.5],  # -3
            [1.0, 1.0, 1.0],  # 0: x-y holds to the grid's edge
            [1.0, 0.5, 0.0],  # +3
            [1.0, 1.0, 1.0],  # +6: the grid's edge, held
        ]
    )
    envelope = {"dxy_mm": dxy, "dz_mm": dz, "success_rate": rate, "successes": rate[..., None].astype(int),
                "cluster_sizes": [2], "seed": 1}  # fmt: skip
    path = tmp_path / "envelope.json"
    path.write_text(json.dumps(envelope_record(envelope)))
    tol = load_tolerances(path)
    assert (tol.xy, tol.z_above, tol.z_below) == pytest.approx((0.016, 0.006, 0.003))
    assert str(path) in tol.source and "x-y held to the grid's edge, 16 mm" in tol.source
    assert "z above held to the grid's edge, 6 mm" in tol.source and "z below" not in tol.source


def test_z_is_asymmetric_and_the_larger_excess_names_the_cause():
    assert classify_failure(True, 0.05, 0.05, ENVELOPE) is None
    assert classify_failure(False, 0.002, 0.005, ENVELOPE) == "z"  # 5 mm too high: beyond +4 mm
    assert classify_failure(False, 0.002, -0.005, ENVELOPE) == "other"  # 5 mm too low: inside -6 mm
    assert classify_failure(False, 0.002, -0.005) == "z"  # the fixed provisional 4 mm
    assert classify_failure(False, 0.002, -0.005, PROVISIONAL) == "z"
    assert classify_failure(False, 0.002, -0.007, ENVELOPE) == "z"
    assert classify_failure(False, 0.012, 0.0, ENVELOPE) == "other" and classify_failure(False, 0.012, 0.0) == "xy"
    assert classify_failure(False, 0.020, -0.007, ENVELOPE) == "xy"  # 1.25 beyond x-y, 1.17 beyond z
    assert classify_failure(False, 0.017, 0.006, ENVELOPE) == "z"  # 1.06 beyond x-y, 1.5 beyond z
    strict = FailureTolerances(0.01, 0.0, 0.004, "held nowhere above")
    assert classify_failure(False, 0.001, 0.0005, strict) == "z"
    assert classify_failure(False, 0.001, 0.0, strict) == "other"
    with pytest.raises(ValueError, match="z_below"):
        FailureTolerances(0.01, 0.004, -0.004, "negative")


def _trial(i: int, success: bool, xy: float, z: float, cause) -> dict:
    return {"index": i, "n_mushrooms": 2 + i % 4, "success": success, "stopped": True, "servo_steps": 3,
            "servo_seconds": 0.2, "xy_error": xy, "z_error": z, "cause": cause, "outrooted": success}  # fmt: skip


def _record(variant: str, seed: int, trials: list[dict]) -> dict:
    return {
        "chapter": "ch6",
        "variant": variant,
        "seed": seed,
        "eval_seed": 61,
        "trials": len(trials),
        "successes": [int(t["success"]) for t in trials],
        "success_rate": float(np.mean([t["success"] for t in trials])),
        "trial_results": trials,
        "causes_per_trial": [t["cause"] for t in trials],
        "causes": {c: sum(t["cause"] == c for t in trials) for c in ("xy", "z", "other")},
        "inference_ms_batch1": 1.0,
        "parameters": {"total": 10},
        "architecture": {"kind": "vq", "vq": True, "reconstruction": True},
    }


def _provisional_trials() -> list[dict]:
    """Four trials, labelled at evaluation time: a success, 5 mm too low, 12 mm aside, 8 mm too low."""
    return [
        _trial(0, True, 0.001, 0.0, None),
        _trial(1, False, 0.002, -0.005, "z"),
        _trial(2, False, 0.012, 0.001, "xy"),
        _trial(3, False, 0.003, -0.008, "z"),
    ]


def test_relabelling_a_record_rereads_every_failure_and_records_the_tolerances():
    record = _record("straight-down", 0, _provisional_trials())
    original = json.loads(json.dumps(record))
    out = relabel_causes(record, ENVELOPE)
    assert [t["cause"] for t in out["trial_results"]] == [None, "other", "other", "z"]
    assert out["causes_per_trial"] == [None, "other", "other", "z"]
    assert out["causes"] == {"xy": 0, "z": 1, "other": 2}
    assert out["cause_tolerances"] == ENVELOPE.as_record()
    assert record == original  # a copy: the loaded record is untouched
    assert relabel_causes(record, PROVISIONAL)["causes_per_trial"] == record["causes_per_trial"]
    broken = _record("vq-rec", 0, [{**_trial(0, False, 0.0, 0.0, "other"), "z_error": None}])
    with pytest.raises(ValueError, match=r"trial_results\[0\] failed but holds no xy_error and z_error"):
        relabel_causes({**broken, "_path": "x/eval.json"}, ENVELOPE)


def _envelope_json(path, tolerances=MEASURED):
    path.write_text(json.dumps({"tolerances": tolerances, "dxy_mm": [0.0], "dz_mm": [0.0]}))
    return path


def test_table_6_2_reads_causes_against_the_runs_envelope_and_names_its_thresholds(tmp_path):
    from reap.ch6.analysis import make_table

    evals = [tmp_path / "vq-rec.json"]
    evals[0].write_text(json.dumps(_record("vq-rec", 0, _provisional_trials())))
    envelope = _envelope_json(tmp_path / "envelope.json")
    rows, causes = make_table(evals, tmp_path / "t.csv", tmp_path / "t.md", tmp_path / "c.csv", envelope=envelope)
    assert (rows[0]["failures_xy"], rows[0]["failures_z"], rows[0]["failures_other"]) == (0, 1, 2)
    assert causes[0]["z_below_tolerance_mm"] == pytest.approx(6.0)
    text = (tmp_path / "t.md").read_text()
    assert "read against the grasp envelope measured in this run" in text
    assert "x–y beyond 16 mm, z more than 4 mm too high or 6 mm too low" in text
    assert str(envelope) in text and "10 mm" not in text
    assert "| 1 × 4 | 0 / 1 / 2 |" in text  # Table 6.2's failures x–y / z / other
    assert "z_below_tolerance_mm" in (tmp_path / "c.csv").read_text().splitlines()[0]

    # without an envelope, the fixed provisional thresholds, and the notes say so
    rows, _ = make_table(evals, tmp_path / "p.csv", tmp_path / "p.md")
    assert (rows[0]["failures_xy"], rows[0]["failures_z"], rows[0]["failures_other"]) == (1, 2, 0)
    text = (tmp_path / "p.md").read_text()
    assert "No grasp envelope was given" in text
    assert "x–y beyond 10 mm, z more than 4 mm too high or 4 mm too low" in text

    holds_nowhere = _envelope_json(tmp_path / "bad.json", {**MEASURED, "xy_mm": None})
    with pytest.raises(ValueError, match=r"bad\.json: the grasp envelope holds nowhere"):
        make_table(evals, tmp_path / "b.csv", tmp_path / "b.md", envelope=holds_nowhere)


def test_reap_findings_relabels_chapter_6_against_the_envelope(tmp_path):
    from reap.chapters import build_findings
    from reap.cli import main

    evals = []
    for variant in ("vq-norec", "cnn-c2f", "yolo-vs"):
        for seed in (0, 1):
            # every failure 5 mm too low: "z" against the fixed 4 mm, inside the envelope's 6 mm
            trials = [_trial(i, i % 3 == 0, 0.002, 0.0 if i % 3 == 0 else -0.005, None if i % 3 == 0 else "z")
                      for i in range(12)]  # fmt: skip
            path = tmp_path / variant / f"seed{seed}" / "eval.json"
            path.parent.mkdir(parents=True)
            path.write_text(json.dumps(_record(variant, seed, trials)))
            evals.append(path)
    envelope = _envelope_json(tmp_path / "envelope.json")

    def finding_4z(out_json):
        return next(f for f in json.loads(out_json.read_text())["findings"] if f["id"] == "4.z")

    build_findings(evals, tmp_path / "plain.json", tmp_path / "plain.md")
    plain = finding_4z(tmp_path / "plain.json")
    assert plain["failures"] == 48 and plain["failures_z"] == 48 and plain["share"] == 1.0

    rows = build_findings(evals, tmp_path / "env.json", tmp_path / "env.md", ch6_envelope=envelope)
    relabelled = finding_4z(tmp_path / "env.json")
    assert relabelled["failures"] == 48 and relabelled["failures_z"] == 0 and relabelled["share"] == 0.0
    assert next(r for r in rows if r["id"] == "4.z")["failures_z"] == 0

    args = ["findings", "--evals", *map(str, evals), "--out-json", str(tmp_path / "cli.json")]
    assert main([*args, "--out-md", str(tmp_path / "cli.md"), "--ch6-envelope", str(envelope)]) == 0
    assert finding_4z(tmp_path / "cli.json")["failures_z"] == 0
