"""Chapter-5 outputs from synthetic evaluations: Table 5.1's statistics and thesis column,
the ResNet18 footnote, Figs 5.7-5.9 written as PNG and PDF, and the CLI entry points."""

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from reap.ch5.analysis import (
    THESIS_TABLE_5_1,
    make_embedding_figure,
    make_figures,
    make_mockup_figure,
    make_table,
    pca_2d,
    summarise,
)
from reap.cli import main
from reap.core.stats import wilson_interval

MOCKUPS = [1 + i % 5 for i in range(10)]  # 10 trials, 2 per mock-up


def _eval(d, variant, seed, successes, **extra):
    tags = {
        "ch5_encoder": "resnet18_frozen" if variant == "VanillaBeT" else "conv_residual",
        "ch5_bottleneck": "vq" if "VQ" in variant else "none",
        "ch5_head": "dense",
    }
    rec = {
        "chapter": "ch5",
        "variant": variant,
        "seed": seed,
        "eval_seed": 9,
        "successes": successes,
        "mockup_ids": MOCKUPS,
        "success_rate": float(np.mean(successes)),
        "threads": 1,
        "parameters": {"total": 1234567, "trainable": 1000000},
        "inference_ms_batch1": 2.0 + seed,
        "inference_ms_per_step": 2.0 + seed,
        "num_inference_steps": None,
        "encoder_pretrained": "false" if variant == "VanillaBeT" else "n/a",
        "tags": tags,
        "training": {"epochs": 4 if "BeT" in variant else 15, "optimiser_steps": 320 if "BeT" in variant else 1200},
        **extra,
    }
    path = d / variant / f"seed{seed}" / "eval.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(rec))
    return str(path)


@pytest.fixture
def evals(tmp_path):
    vq = [[1] * 10, [1] * 8 + [0, 0], [1] * 9 + [0]]  # rates 1.0, 0.8, 0.9
    plain = [[1, 0] * 5, [0] * 10, [1] * 10]  # rates 0.5, 0.0, 1.0
    paths = [_eval(tmp_path, "ConvVQDense", s, vq[s]) for s in range(3)]
    paths += [_eval(tmp_path, "ConvDense", s, plain[s]) for s in range(3)]
    paths.append(_eval(tmp_path, "VanillaBeT", 0, [0] * 10))
    return paths


def test_table_statistics_thesis_column_and_footnote(evals, tmp_path):
    rows = make_table(evals, tmp_path / "t.csv", tmp_path / "t.md")
    assert [r["variant"] for r in rows] == ["VanillaBeT", "ConvDense", "ConvVQDense"]  # the thesis's order
    vq = rows[2]
    assert vq["success_mean"] == pytest.approx(0.9) and vq["success_std"] == pytest.approx(0.1)
    assert (vq["n_seeds"], vq["trials_per_seed"], vq["trials_total"]) == (3, "10", 30)
    assert (vq["ci95_low"], vq["ci95_high"]) == pytest.approx(wilson_interval(27, 30))
    assert (vq["thesis_success_mean"], vq["thesis_success_std"]) == (0.90, 0.08)
    assert vq["difference"] == pytest.approx(0.0)
    assert vq["inference_ms_batch1"] == pytest.approx(3.0) and vq["parameters"] == 1234567
    plain = rows[1]
    assert plain["success_mean"] == pytest.approx(0.5) and plain["success_std"] == pytest.approx(0.5)
    assert plain["thesis_success_mean"] == THESIS_TABLE_5_1["ConvDense"][2]
    # mock-up 1 holds trials 0 and 5: seeds give 1/2, 0/2 and 2/2
    assert plain["success_mockup1"] == pytest.approx(np.mean([0.5, 0.0, 1.0]))
    assert math.isnan(rows[0]["success_std"])  # one seed: no spread

    with open(tmp_path / "t.csv") as fh:
        table = list(csv.DictReader(fh))
    assert table[2]["variant"] == "ConvVQDense" and float(table[2]["success_mean"]) == pytest.approx(0.9)
    assert table[2]["thesis_success_mean"] == "0.9000" and table[0]["success_std"] == ""
    md = (tmp_path / "t.md").read_text()
    assert "| ConvVQDense | Conv residual | VQ |" in md and "0.90 ± 0.10" in md and "0.90 ± 0.08" in md
    assert "VanillaBeT†" in md and "† The frozen ResNet18 encoder ran with randomly initialised" in md
    assert "3 × 10" in md and "1,234,567" in md and "evaluation seed 9" in md
    # what each row's training was given: epochs and optimiser steps, from the checkpoints' meta
    assert (vq["epochs"], vq["optimiser_steps"], rows[0]["epochs"]) == ("15", "1200", "4")
    assert "| 15 (1200) |" in md and "| 4 (320) |" in md and "Epochs (steps): the training each row" in md


def test_two_files_for_one_seed_are_an_error(evals):
    with pytest.raises(ValueError, match="more than one eval.json for a seed"):
        summarise(evals + [evals[0]])


def test_mockup_figure_bars_are_per_seed_means(evals, tmp_path):
    stats = make_mockup_figure(evals, tmp_path / "f.png", tmp_path / "f.pdf")
    mean, std = stats["ConvVQDense"][5]  # trials 4 and 9: seeds give 2/2, 1/2 and 1/2
    assert mean == pytest.approx(np.mean([1.0, 0.5, 0.5])) and std == pytest.approx(np.std([1, 0.5, 0.5], ddof=1))
    assert (tmp_path / "f.png").read_bytes()[:4] == b"\x89PNG" and (tmp_path / "f.pdf").read_bytes()[:4] == b"%PDF"


def test_pca_is_deterministic_and_ordered():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(50, 3)) * [5.0, 1.0, 0.1]
    proj, ratio = pca_2d(x)
    again, _ = pca_2d(x.copy())
    np.testing.assert_array_equal(proj, again)
    assert ratio[0] > ratio[1] > 0 and ratio.sum() <= 1.0
    assert np.var(proj[:, 0]) == pytest.approx(np.var(x[:, 0] - x[:, 0].mean()), rel=0.05)


def _npz(path, n, dim, quantised):
    rng = np.random.default_rng(n)
    emb = rng.normal(size=(n, dim)).astype(np.float32)
    if quantised:
        emb = np.round(emb)
    np.savez(path, embeddings=emb, step=np.arange(n), trial=np.zeros(n, int), mockup_id=np.ones(n, int))
    return str(path)


def _trace(path, hz, seconds):
    t = np.arange(int(hz * seconds) + 1) / hz
    np.savez(
        path,
        t=t,
        x=0.4 + 0.01 * t,
        y=0 * t,
        z=0.28 - 0.005 * t,
        yaw=0.1 * t,
        close=(t > 5).astype(float),
        success=np.array(True),
        mockup_id=np.array(1),
        trial=np.array(0),
    )
    return str(path)


def test_figures_and_cli(evals, tmp_path):
    vq, plain = _npz(tmp_path / "vq.npz", 40, 12, True), _npz(tmp_path / "plain.npz", 30, 12, False)
    ratios = make_embedding_figure(vq, plain, tmp_path / "e.png", tmp_path / "e.pdf")
    assert all(0 < r[0] <= 1 for r in ratios.values())
    agent, expert = _trace(tmp_path / "a.npz", 3, 20), _trace(tmp_path / "x.npz", 30, 18)
    written = make_figures(evals, agent, expert, vq, plain, tmp_path / "figs")
    assert sorted(p.rsplit("/", 1)[1] for p in written) == [
        "fig_5_7.pdf",
        "fig_5_7.png",
        "fig_5_8.pdf",
        "fig_5_8.png",
        "fig_5_9.pdf",
        "fig_5_9.png",
    ]
    assert (
        main(["ch5-table", "--evals", *evals, "--out-csv", str(tmp_path / "c.csv"), "--out-md", str(tmp_path / "c.md")])
        == 0
    )
    assert (
        main(
            [
                "ch5-figures",
                "--evals",
                *evals,
                "--agent-trace",
                agent,
                "--expert-trace",
                expert,
                "--embeddings-vq",
                vq,
                "--embeddings-plain",
                plain,
                "--out-dir",
                str(tmp_path / "cli"),
            ]
        )
        == 0
    )
    assert (tmp_path / "c.md").is_file() and (tmp_path / "cli" / "fig_5_9.pdf").is_file()
    assert not list(tmp_path.glob("**/.*.png"))  # no temporary files left behind


def test_seen_and_held_out_mockups_and_the_expert_row(evals, tmp_path):
    expert = _eval(tmp_path, "Expert", 0, [1] * 10, encoder_pretrained="n/a", parameters={})
    rows = make_table(evals + [expert], tmp_path / "t.csv", tmp_path / "t.md")
    assert rows[0]["variant"] == "Expert" and rows[0]["thesis_success_mean"] is None
    assert rows[0]["encoder"] == "privileged state"
    plain = next(r for r in rows if r["variant"] == "ConvDense")
    # ConvDense seed 0 succeeds on the even trials: 4 of the 8 on mock-ups 1-4, and trial 4
    # but not trial 9 of mock-up 5; seeds 1 and 2 fail and succeed throughout.
    assert plain["success_seen_mean"] == pytest.approx(np.mean([0.5, 0.0, 1.0]))
    assert plain["success_held_out_mean"] == pytest.approx(np.mean([0.5, 0.0, 1.0]))
    assert plain["success_held_out_std"] == pytest.approx(0.5)
    md = (tmp_path / "t.md").read_text()
    assert "Mock-up 5 (held out)" in md and "| Expert |" in md and "privileged state" in md


def test_scaling_summary_figure_and_paired_test(tmp_path):
    from reap.ch5.scaling import make_scaling_figure

    paths = []
    for n, (plain, vq) in {10: ([0] * 10, [1, 0] * 5), 40: ([1] * 10, [1] * 10)}.items():
        for seed in range(3):
            for variant, succ in (("ConvDense", plain), ("ConvVQDense", vq)):
                p = tmp_path / variant / f"n{n}" / f"seed{seed}"
                p.mkdir(parents=True)
                (p / "eval.json").write_text(
                    json.dumps(
                        {
                            "variant": variant,
                            "seed": seed,
                            "successes": succ,
                            "mockup_ids": MOCKUPS,
                            "n_demonstrations": n,
                        }
                    )
                )
                paths.append(str(p / "eval.json"))
    rows = make_scaling_figure(paths, tmp_path / "f.png", tmp_path / "f.pdf", tmp_path / "s.csv")
    assert [(r["variant"], r["n_demonstrations"]) for r in rows] == [
        ("ConvDense", 10),
        ("ConvDense", 40),
        ("ConvVQDense", 10),
        ("ConvVQDense", 40),
    ]
    vq10 = rows[2]
    assert vq10["success_mean"] == pytest.approx(0.5) and vq10["held_out_mean"] == pytest.approx(0.5)
    # 3 seeds x 5 trials where only VQ succeeds, the same 5 trials in every seed: 15 discordant
    # pairs but 5 scenes, so the exact sign-flip p is 2 / 2**5, not McNemar's pooled 2 / 2**15
    assert (vq10["paired_vs"], vq10["only_this"], vq10["only_other"]) == ("ConvDense", 15, 0)
    assert vq10["paired_p"] == pytest.approx(2 * 0.5**5)
    assert rows[3]["paired_p"] == 1.0  # no discordant trial
    assert (tmp_path / "f.png").stat().st_size > 1000 and (tmp_path / "f.pdf").is_file()


def test_a_seed_without_trials_is_an_error_not_a_nan(tmp_path):
    # A seed whose evaluation recorded no trials used to become NaN in the mean while
    # still counting as a seed; now the table names the file.
    good = _eval(tmp_path, "ConvDense", 0, [1] * 10)
    empty = Path(_eval(tmp_path, "ConvDense", 1, [1] * 10))
    empty.write_text(
        json.dumps({**json.loads(empty.read_text()), "successes": [], "mockup_ids": [], "success_rate": None})
    )
    with pytest.raises(ValueError, match=r"seed1/eval.json: eval.json has no trials"):
        make_table([good, empty], tmp_path / "t.csv", tmp_path / "t.md")


def test_table_notes_come_from_the_evaluations(tmp_path):
    # The notes used to say "plans 16 actions and 8 are executed" and "within 30 s" whatever ran.
    paths = [
        _eval(
            tmp_path, "ConvDP", 0, [1] * 10, num_inference_steps=10, pred_horizon=12, exec_horizon=6, max_seconds=20.0
        ),
        _eval(tmp_path, "ConvDense", 0, [0] * 10, pred_horizon=1, exec_horizon=1, max_seconds=20.0),
    ]
    make_table(paths, tmp_path / "t.csv", tmp_path / "t.md")
    md = (tmp_path / "t.md").read_text()
    assert "plans 12 actions and 6 are executed" in md and "16 actions" not in md
    assert "within 20 s" in md and "within 30 s" not in md
