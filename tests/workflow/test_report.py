"""The Markdown report gathers tables, figures, run times and provenance."""

from __future__ import annotations

import numpy as np

from reap.ch4.analysis import make_table, make_trajectory_figure
from reap.chapters import build_report
from reap.core.report import read_benchmarks

from ch4.test_analysis import write_eval, write_trace

BENCH_HEADER = "s\th:m:s\tmax_rss\tmax_vms\tmax_uss\tmax_pss\tio_in\tio_out\tmean_load\tcpu_time\n"


def make_outputs(root):
    results = root / "results"
    evals = [
        write_eval(results / "ch4", v, s, [1, 0, 1])
        for v in ("expert_only-partial-gray", "random_expert-full-depth")
        for s in (0, 1)
    ]
    tables = [results / "ch4" / "table_4_2.csv", results / "ch4" / "table_4_2.md"]
    make_table(evals, *tables)
    agent = write_trace(root / "agent.npz", 50)
    figures = [results / "ch4" / "fig_4_5.png", results / "ch4" / "fig_4_5.pdf"]
    make_trajectory_figure(agent, agent, *figures)
    benches = []
    for rule, seconds in (("ch4_train", (10.0, 30.0)), ("ch4_evaluate", (5.0,))):
        for i, s in enumerate(seconds):
            p = results / "benchmarks" / rule / f"job{i}.tsv"
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_text(BENCH_HEADER + f"{s}\t0:00:{int(s):02d}\t{100 + i}\t1\t1\t1\t0\t0\t50\t{s}\n")
            benches.append(p)
    config = root / "config" / "config.yaml"
    config.parent.mkdir(parents=True)
    config.write_text("seeds: [0, 1, 2]\n")
    return results, tables + figures + benches + [config]


def test_report_embeds_table_and_figure(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    results, inputs = make_outputs(tmp_path)
    out = results / "report.md"
    text = build_report([p.relative_to(tmp_path) for p in inputs], out)
    assert out.read_text() == text
    assert "## Chapter 4" in text
    assert "| Expert only | Partial | Grayscale |" in text  # the table itself, embedded
    assert "![Fig 4.5" in text and "(ch4/fig_4_5.png)" in text  # relative to report.md
    assert "[PDF](ch4/fig_4_5.pdf)" in text and "[CSV](ch4/table_4_2.csv)" in text
    assert "| ch4_train | 2 | 0.7 | 20.0 | 30.0 | 101 |" in text
    assert "## Provenance" in text and "Commit:" in text and "torch" in text
    assert "`config/config.yaml` sha256" in text
    assert "mlflow ui --backend-store-uri" in text
    assert "not yet part of the workflow" in text  # later chapters listed as pending


def test_report_needs_existing_inputs(tmp_path):
    import pytest

    with pytest.raises(FileNotFoundError, match="missing.md"):
        build_report([tmp_path / "results" / "ch4" / "missing.md"], tmp_path / "r.md")


def test_read_benchmarks_tolerates_na(tmp_path):
    p = tmp_path / "benchmarks" / "rule_x" / "a.tsv"
    p.parent.mkdir(parents=True)
    p.write_text(BENCH_HEADER + "1.5\t0:00:01\tNA\tNA\tNA\tNA\tNA\tNA\tNA\tNA\n")
    stats = read_benchmarks([p])
    assert stats["rule_x"]["jobs"] == 1 and stats["rule_x"]["total_s"] == 1.5
    assert np.isnan(stats["rule_x"]["max_rss_mb"])
