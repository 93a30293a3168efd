"""The RepL localisation probe: its scenes, its floors, and that its networks learn."""

from __future__ import annotations

import json

import numpy as np
import pytest

from reap.ch7b.probe import (
    DEFAULT_RUNS,
    VARIANTS,
    ProbeData,
    SceneConfig,
    baselines,
    draw_scenes,
    load_ch7b_settings,
    markdown_table,
    parse_runs,
    train_run,
    variant_encoder_spec,
    write_probe,
)

CFG = SceneConfig()
pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_scenes_are_seeded_and_their_labels_follow_the_caps():
    a, b = draw_scenes(16, 3), draw_scenes(16, 3)
    np.testing.assert_array_equal(a.rgb, b.rgb)
    assert a.rgb.shape == (16, CFG.height, CFG.width, 3) and a.rgb.dtype == np.uint8
    assert not np.array_equal(a.rgb, draw_scenes(16, 4).rgb)
    for i in range(16):
        caps = a.caps[i][~np.isnan(a.caps[i, :, 0])]
        assert CFG.caps[0] <= len(caps) <= CFG.caps[1]
        target = int(np.argmin(np.linalg.norm(caps - a.centre[i], axis=1)))
        assert np.allclose(caps[target], a.centre[i])
        assert a.rank[i] == int(np.sum(caps[:, 0] < caps[target, 0]))  # rank left to right
        assert np.linalg.norm(a.hint[i] - a.centre[i]) <= CFG.hint_radius + 1e-9
        spacing = np.linalg.norm(caps[:, None] - caps[None], axis=-1) + np.eye(len(caps)) * 1e9
        assert spacing.min() > 2 * CFG.radius[1]  # caps never overlap


def test_the_target_cap_is_drawn_where_its_centre_says():
    s = draw_scenes(8, 5)
    for rgb, (u, v) in zip(s.rgb, s.centre, strict=True):
        cap = rgb[int(v), int(u)].astype(float).mean()
        assert cap > 150 and cap > rgb.astype(float).mean() + 50  # bright cap on dark compost


def test_the_floors_are_the_hint_and_the_mean():
    settings = load_ch7b_settings("config/config.yaml")
    data = ProbeData(draw_scenes(128, 1), "coords", CFG, settings["goal"])
    floors = baselines(data, CFG)
    assert 0.4 * CFG.hint_radius < floors["hint_px"] < CFG.hint_radius
    assert floors["mean_centre_px"] > 4 * floors["hint_px"]
    assert 0.25 <= floors["most_common_cap_accuracy"] <= 0.6


def test_each_goal_mode_puts_the_hint_in_as_chapter_7b_does():
    settings = load_ch7b_settings("config/config.yaml")
    scenes = draw_scenes(4, 2)
    drawn = ProbeData(scenes, "drawn", CFG, settings["goal"]).images
    coords = ProbeData(scenes, "coords", CFG, settings["goal"]).images
    mapped = ProbeData(scenes, "map", CFG, settings["goal"]).images
    assert coords.shape[1] == 3 and mapped.shape[1] == 4
    assert not np.array_equal(drawn.numpy(), coords.numpy())  # the cross
    u, v = scenes.hint[0].astype(int)
    assert mapped[0, 3, v, u] > mapped[0, 3].float().mean()  # the distance map peaks at the hint


def test_variants_change_chapter_7b_encoder_one_part_at_a_time():
    base = load_ch7b_settings("config/config.yaml")["encoder"]
    assert variant_encoder_spec("repl", base) == base
    assert variant_encoder_spec("repl-no-mesh", base) == {**base, "mesh_steps": 0}
    keypoints = variant_encoder_spec("resnet18-keypoints", base)
    assert keypoints["type"] == "resnet18" and keypoints["pool"] == "spatial_softmax"
    assert keypoints["width"] == base["resnet_width"]
    assert {v for v, _ in parse_runs(DEFAULT_RUNS)} <= set(VARIANTS)
    with pytest.raises(ValueError, match="expected <variant>:<mode>"):
        parse_runs(["repl:pixels"])


def test_a_probe_network_learns_the_target_from_the_hint():
    # With the hint's coordinates the network can pass them through: 80 steps take it well
    # below the mean centre's error (measured: 22.6 px at step 1, 15.1 px at 80, the mean
    # 22.5; to beat the hint itself it must find the caps).
    settings = load_ch7b_settings("config/config.yaml")
    train = ProbeData(draw_scenes(256, 1), "coords", CFG, settings["goal"])
    heldout = ProbeData(draw_scenes(64, 2), "coords", CFG, settings["goal"])
    spec = variant_encoder_spec("resnet18-average", settings["encoder"])
    rows = train_run(
        "resnet18-average", "coords", train, heldout, encoder_spec=spec, cfg=CFG, steps=[1, 80], seed=0,
        progress=False, **settings["optimiser"],
    )  # fmt: skip
    floor = baselines(heldout, CFG)["mean_centre_px"]
    assert rows[-1]["error_px"] < 0.75 * floor < rows[0]["error_px"]


def test_the_probe_writes_its_rows_and_table(tmp_path):
    kw = {"config_path": "config/config.yaml", "runs": ["repl:coords", "resnet18-average:map"], "steps": [2]}
    r = write_probe(tmp_path / "p.json", tmp_path / "p.md", train_scenes=32, heldout_scenes=16, progress=False, **kw)
    assert json.loads((tmp_path / "p.json").read_text())["rows"] == r["rows"]
    assert [row["run"] for row in r["rows"]] == ["repl:coords", "resnet18-average:map"]
    assert "slots" in r["rows"][0] and "slots" not in r["rows"][1]
    assert (tmp_path / "p.md").read_text() == markdown_table(r)


def test_the_benchmark_times_a_probe_step_of_each_encoder():
    from reap.ch7b.benchmark import probe_figures

    figures = probe_figures(0.05, 1)
    assert set(figures) == {"ch7b_probe_repl_ms_per_step_batch16", "ch7b_probe_resnet18-average_ms_per_step_batch16"}
    assert all(v > 0 for v in figures.values())
