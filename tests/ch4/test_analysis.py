"""Table 4.2 and Fig 4.5 from synthetic evaluation results and traces."""

from __future__ import annotations

import csv
import json
import math
import os

import numpy as np
import pytest

from reap.ch4.analysis import (
    THESIS_TABLE_4_2,
    make_table,
    make_trajectory_figure,
)
from reap.core.stats import wilson_interval


def write_eval(dirpath, variant, seed, successes, *, episode_seed=12345, inference_ms=0.8, **extra):
    approach, randomisation, observation = variant.split("-")
    record = {
        "chapter": "ch4",
        "variant": variant,
        "seed": seed,
        "randomisation": randomisation,
        "observation": observation,
        "episodes": len(successes),
        "episode_seed": episode_seed,
        "successes": successes,
        "success_rate": sum(successes) / len(successes),
        "steps": [100] * len(successes),
        "inference_ms_mean": inference_ms,
        **extra,
    }
    path = dirpath / variant / f"seed{seed}" / "eval.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record))
    return path


def read_csv(path):
    with open(path, newline="") as fh:
        return {row["variant"]: row for row in csv.DictReader(fh)}


@pytest.fixture
def evals(tmp_path):
    paths = []
    # random_expert-full-gray: 3 seeds of 10 episodes, rates 0.8, 0.7, 0.9.
    for seed, k in zip((0, 1, 2), (8, 7, 9)):
        paths.append(write_eval(tmp_path, "random_expert-full-gray", seed, [1] * k + [0] * (10 - k)))
    # expert_only-partial-depth: 2 seeds, rates 1.0 and 0.5.
    paths.append(write_eval(tmp_path, "expert_only-partial-depth", 0, [1, 1, 1, 1]))
    paths.append(write_eval(tmp_path, "expert_only-partial-depth", 1, [1, 0, 1, 0]))
    # expert_only-partial-gray: one seed.
    paths.append(write_eval(tmp_path, "expert_only-partial-gray", 0, [1, 1, 0, 1, 1]))
    return paths


def test_table_means_std_and_thesis_column(tmp_path, evals):
    out_csv, out_md = tmp_path / "t" / "table.csv", tmp_path / "t" / "table.md"
    make_table(evals, out_csv, out_md)
    rows = read_csv(out_csv)
    assert set(rows) == {"random_expert-full-gray", "expert_only-partial-depth", "expert_only-partial-gray"}

    r = rows["random_expert-full-gray"]
    assert float(r["success_mean_pct"]) == pytest.approx(80.0)
    assert float(r["success_std_pct"]) == pytest.approx(10.0)  # sample std of 80, 70, 90
    assert int(r["n_seeds"]) == 3 and r["episodes_per_seed"] == "10" and int(r["episodes_total"]) == 30
    assert r["seeds"] == "0;1;2"
    assert float(r["thesis_success_pct"]) == THESIS_TABLE_4_2[("random_expert", "full", "gray")] == 78.0
    assert float(r["difference_pct"]) == pytest.approx(2.0)
    low, high = wilson_interval(24, 30)
    assert float(r["ci95_low_pct"]) == pytest.approx(100 * low, abs=0.01)
    assert float(r["ci95_high_pct"]) == pytest.approx(100 * high, abs=0.01)
    assert float(r["inference_ms_mean"]) == pytest.approx(0.8)

    d = rows["expert_only-partial-depth"]
    assert float(d["success_mean_pct"]) == pytest.approx(75.0)
    assert float(d["success_std_pct"]) == pytest.approx(math.sqrt(2 * 25.0**2), abs=0.01)
    assert d["thesis_success_pct"] == "" and d["difference_pct"] == ""

    g = rows["expert_only-partial-gray"]
    assert float(g["thesis_success_pct"]) == 90.0
    assert g["success_std_pct"] == ""  # one seed: no spread

    md = out_md.read_text()
    assert "Wilson" in md and "ddof = 1" in md
    assert "| Random + Expert | Full | Grayscale | 80.0 ± 10.0 |" in md
    assert "| 78 | +2.0 |" in md
    depth_line = next(line for line in md.splitlines() if "Depth" in line)
    assert "—" in depth_line
    # gray rows before depth rows, as in the thesis
    lines = [line for line in md.splitlines() if line.startswith("| Expert") or line.startswith("| Random")]
    assert [("Depth" in line) for line in lines] == [False, False, True]
    assert "episode seed 12345" in md


def test_table_is_deterministic_and_leaves_no_temp_files(tmp_path, evals):
    out = tmp_path / "o"
    make_table(evals, out / "a.csv", out / "a.md")
    first = (out / "a.csv").read_bytes(), (out / "a.md").read_bytes()
    make_table(list(reversed(evals)), out / "a.csv", out / "a.md")
    assert ((out / "a.csv").read_bytes(), (out / "a.md").read_bytes()) == first
    assert sorted(p.name for p in out.iterdir()) == ["a.csv", "a.md"]
    umask = os.umask(0)
    os.umask(umask)
    assert (out / "a.csv").stat().st_mode & 0o777 == 0o666 & ~umask  # not mkstemp's 0600


def test_table_approach_field_wins_over_name(tmp_path):
    p = write_eval(tmp_path, "expert_only-full-gray", 0, [1, 0], approach="expert_only")
    make_table([p], tmp_path / "x.csv", tmp_path / "x.md")
    assert float(read_csv(tmp_path / "x.csv")["expert_only-full-gray"]["thesis_success_pct"]) == 58.0


def test_table_rejects_duplicate_seed(tmp_path):
    a = write_eval(tmp_path / "a", "expert_only-full-gray", 0, [1])
    b = write_eval(tmp_path / "b", "expert_only-full-gray", 0, [0])
    with pytest.raises(ValueError, match="more than one eval.json"):
        make_table([a, b], tmp_path / "x.csv", tmp_path / "x.md")


def test_table_unpaired_episodes_are_flagged(tmp_path):
    a = write_eval(tmp_path, "expert_only-full-gray", 0, [1], episode_seed=1)
    b = write_eval(tmp_path, "random_expert-full-gray", 0, [1], episode_seed=2)
    make_table([a, b], tmp_path / "x.csv", tmp_path / "x.md")
    assert "not paired" in (tmp_path / "x.md").read_text()


def test_wilson_interval_known_values():
    low, high = wilson_interval(0, 10)
    assert low == 0.0 and high == pytest.approx(0.2775, abs=1e-4)
    low, high = wilson_interval(45, 50)
    assert (low, high) == pytest.approx((0.7864, 0.9565), abs=1e-3)


def write_trace(path, n, *, lag=0.0):
    t = np.linspace(0, 8, n)
    np.savez(
        path,
        t=t,
        x=0.05 * np.cos(t - lag),
        z=0.2 - 0.1 * np.exp(-((t - 3 - lag) ** 2)),
        yaw=np.clip(t - 4 - lag, 0, 1.5),
        finger_force=np.where(t > 3 + lag, 1.0, 0.0),
    )
    return path


def test_trajectory_figure_written(tmp_path):
    agent_dir = tmp_path / "ch4" / "random_expert-partial-gray" / "seed0"
    agent_dir.mkdir(parents=True)
    agent = write_trace(agent_dir / "trace.npz", 120, lag=0.3)
    expert = write_trace(tmp_path / "expert.npz", 110)
    png, pdf = tmp_path / "fig" / "fig_4_5.png", tmp_path / "fig" / "fig_4_5.pdf"
    make_trajectory_figure(agent, expert, png, pdf)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    assert pdf.read_bytes()[:5] == b"%PDF-" and pdf.stat().st_size > 5_000
    assert sorted(p.name for p in png.parent.iterdir()) == ["fig_4_5.pdf", "fig_4_5.png"]


def test_trajectory_figure_accepts_mappings_and_checks_keys(tmp_path):
    t = np.arange(5.0)
    good = {"t": t, "x": t, "z": t, "yaw": t, "finger_force": t}
    make_trajectory_figure(good, good, tmp_path / "a.png", tmp_path / "a.pdf", title="test")
    assert (tmp_path / "a.png").stat().st_size > 0
    bad = {k: v for k, v in good.items() if k != "yaw"}
    with pytest.raises(ValueError, match="yaw"):
        make_trajectory_figure(bad, good, tmp_path / "b.png", tmp_path / "b.pdf")


def test_table_refuses_records_whose_fields_disagree(tmp_path):
    # The mean comes from the same per-episode successes as the interval; a success_rate
    # that disagrees with them (a hand-edited or stale file) is an error naming the file.
    bad = write_eval(tmp_path, "expert_only-full-gray", 0, [1, 0, 0, 0], success_rate=0.75)
    with pytest.raises(ValueError, match=r"seed0/eval.json: success_rate 0.75 disagrees"):
        make_table([bad], tmp_path / "x.csv", tmp_path / "x.md")
    empty = write_eval(tmp_path / "e", "expert_only-full-gray", 1, [0])
    empty.write_text(json.dumps({**json.loads(empty.read_text()), "successes": [], "success_rate": None}))
    with pytest.raises(ValueError, match=r"seed1/eval.json: eval.json has no trials"):
        make_table([empty], tmp_path / "y.csv", tmp_path / "y.md")
