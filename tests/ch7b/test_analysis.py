"""Tables 7.2 and 7.3 from evaluation records: cells, failure split, pairs, refusals."""

import json

import pytest

from reap.ch7b.analysis import THESIS_TABLE_7_2, THESIS_TABLE_7_3, make_tables


def _eval(tmp_path, pipeline, mode, seed, outcomes, scenes="abc"):
    path = tmp_path / f"{pipeline}-{mode}-{seed}.json"
    successes = [int(o == "picked") for o in outcomes]
    path.write_text(
        json.dumps(
            {
                "pipeline": pipeline, "mode": mode, "seed": seed, "successes": successes, "outcomes": outcomes,
                "scene_sha256": [f"{scenes}{i}" for i in range(len(outcomes))],
                "success_rate": sum(successes) / len(successes),
            }
        )
    )  # fmt: skip
    return path


P, W, M = "picked", "wrong mushroom", "missed"


def test_cells_pairs_and_the_thesis_columns(tmp_path):
    paths = []
    for seed in range(3):
        paths.append(_eval(tmp_path, "DP", "coords", seed, [P, W, M, M]))
        paths.append(_eval(tmp_path, "ModifiedDP", "coords", seed, [P, P, P, W]))
        paths.append(_eval(tmp_path, "DP", "map", seed, [P, P, M, M]))
    rows, pairs = make_tables(paths, tmp_path / "t.csv", tmp_path / "p.csv", tmp_path / "t.md")
    by = {(r["pipeline"], r["mode"]): r for r in rows}
    dp = by[("DP", "coords")]
    assert dp["success_mean"] == pytest.approx(0.25) and dp["success_std"] == pytest.approx(0.0)
    assert dp["wrong_mushroom_rate"] == pytest.approx(0.25) and dp["missed_rate"] == pytest.approx(0.5)
    assert (
        dp["thesis_sim"] == THESIS_TABLE_7_2["DP"]["coords"] and dp["thesis_real"] == THESIS_TABLE_7_3["DP"]["coords"]
    )
    assert by[("DP", "map")]["thesis_sim"] is None and by[("DP", "map")]["thesis_real"] == 0.92
    (pair,) = [p for p in pairs if p["mode"] == "coords"]
    assert (pair["pipeline"], pair["versus"]) == ("ModifiedDP", "DP")
    assert pair["difference"] == pytest.approx(0.5) and (pair["only_this"], pair["only_other"]) == (6, 0)
    assert pair["paired_p"] == pytest.approx(0.5)  # six discordant pairs, but two scenes, the same in every seed
    md = (tmp_path / "t.md").read_text()
    assert "**Table 7.2**" in md and "**Table 7.3**" in md and "real robot" in md and "wrong 25%" in md


def test_evaluations_on_different_scenes_or_repeated_seeds_are_refused(tmp_path):
    a = _eval(tmp_path, "DP", "drawn", 0, [P, M])
    b = _eval(tmp_path, "ModifiedDP", "drawn", 0, [P, P], scenes="other")
    with pytest.raises(ValueError, match="same scenes"):
        make_tables([a, b], tmp_path / "t.csv", tmp_path / "p.csv", tmp_path / "t.md")
    c = tmp_path / "copy.json"
    c.write_text(a.read_text())
    with pytest.raises(ValueError, match="second eval.json"):
        make_tables([a, c], tmp_path / "t.csv", tmp_path / "p.csv", tmp_path / "t.md")


def _readout(tmp_path, pipeline, mode, seed, x, y):
    path = tmp_path / f"{pipeline}-{mode}-{seed}.readout.json"
    path.write_text(json.dumps({"pipeline": pipeline, "mode": mode, "seed": seed, "target_pixel_r2": {"x": x, "y": y}}))
    return path


def test_each_seeds_target_readout_stands_beside_its_success(tmp_path):
    evals = [_eval(tmp_path, "DP", "drawn", 0, [P, P]), _eval(tmp_path, "DP", "drawn", 1, [M, M])]
    readouts = [_readout(tmp_path, "DP", "drawn", 0, 0.93, 0.98), _readout(tmp_path, "DP", "drawn", 1, 0.17, 0.95)]
    (row,), _ = make_tables(evals, tmp_path / "t.csv", tmp_path / "p.csv", tmp_path / "t.md", readouts)
    assert row["target_x_r2"] == pytest.approx(0.55) and row["target_y_r2"] == pytest.approx(0.965)
    md = (tmp_path / "t.md").read_text()
    assert "| DP | Pixel drawn | 0 | 0.93 | 0.98 | 100% |" in md and "| DP | Pixel drawn | 1 | 0.17 | 0.95 | 0% |" in md
    assert "target_x_r2" in (tmp_path / "t.csv").read_text().splitlines()[0]
    # without readouts the table is as before: no readout section, the means missing
    (row,), _ = make_tables(evals, tmp_path / "t.csv", tmp_path / "p.csv", tmp_path / "t.md")
    assert "features determine" not in (tmp_path / "t.md").read_text()
    bad = tmp_path / "bad.readout.json"
    bad.write_text(json.dumps({"pipeline": "DP", "mode": "drawn", "seed": 0}))
    with pytest.raises(ValueError, match="bad.readout.json: readout.json lacks target_pixel_r2"):
        make_tables(evals, tmp_path / "t.csv", tmp_path / "p.csv", tmp_path / "t.md", [bad])
