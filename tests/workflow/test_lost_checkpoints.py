"""A checkpoint lost after its evaluation was written is rebuilt by the plain command.

Snakemake removes a job's outputs before it runs, so a forced retrain killed mid-way leaves
an eval.json whose model.pt and train_metrics.json are gone; Snakemake treats such a file
as a deleted intermediate unless it is a target.  Dry runs on a complete smoke layout of
empty files (fast: no job runs).
"""

from __future__ import annotations

import os
import re
import time

from conftest import copy_workflow, job_counts, run_snakemake

SMOKE = ("--configfile", "config/smoke.yaml")


def _complete_layout(root):
    """Every output of the smoke DAG (benchmarks included), as empty files of one mtime."""
    fresh = run_snakemake("-n", *SMOKE, cwd=root)
    assert fresh.returncode == 0, fresh.stdout[-3000:]
    listed = re.findall(r"^\s+(?:output|log|benchmark): (.+)$", fresh.stdout, flags=re.MULTILINE)
    files = {f.strip() for line in listed for f in line.split(", ")}
    then = time.time() - 3600
    for name in files:
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("")
        os.utime(path, (then, then))
    return files


def test_the_plain_command_retrains_every_lost_checkpoint_and_what_follows(tmp_path):
    root = copy_workflow(tmp_path)
    files = _complete_layout(root)
    lost = {
        # the killed forced retrain: Snakemake had removed both outputs of the job
        "ch5": ["results/ch5/ConvDense/seed0/model.pt", "results/ch5/ConvDense/seed0/train_metrics.json"],
        "ch4": ["results/ch4/expert_only-full-gray/seed0/model.pt"],
        "ch6": ["results/ch6/vq-rec/seed0/train_metrics.json"],  # a bundled policy: its bundle follows
        "ch7a": ["results/ch7a/lift/BeT/seed0/model.pt"],
        "ch7b": ["results/ch7b/DP/map/seed0/model.pt"],
    }
    for paths in lost.values():
        for path in paths:
            assert path in files, path
            (root / path).unlink()
    dry = run_snakemake("-n", "-p", *SMOKE, cwd=root)
    assert dry.returncode == 0, dry.stdout[-3000:]
    counts = job_counts(dry.stdout)
    for chapter in lost:
        assert counts.get(f"{chapter}_train") == counts.get(f"{chapter}_evaluate") == 1, (chapter, counts)
    for rule in ("ch4_table", "ch5_table", "ch6_table", "ch7a_table", "ch7b_tables", "findings", "report"):
        assert counts.get(rule) == 1, (rule, counts)
    # ch6/vq-rec's bundle; a dry run also lists ch4's bundled model, whose eval.json merges the rounds
    # that chapter 4's decide_round checkpoint (rerun: a round 0 changed) names (rules/rounds.smk)
    bundled = set(re.findall(r"reap bundle-export .*--policy-id (\S+)", dry.stdout))
    assert "ch6/vq-rec/seed0" in bundled and bundled <= {"ch6/vq-rec/seed0", "ch4/random_expert-full-gray/seed0"}, (
        bundled
    )
    assert re.search(r"reap ch5-train --variant ConvDense .*--seed 0\b", dry.stdout), dry.stdout[-3000:]
    data = {r for r in counts if re.search(r"generate|tune|source|_obs|shard|spiral|demo|detection", r)}
    assert not data, counts  # the data and the studies are intact: only the lost runs and what follows
