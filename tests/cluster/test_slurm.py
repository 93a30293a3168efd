"""The workflow's SLURM profile against a real SLURM: a tiny chapter-4 target submitted
through snakemake-executor-plugin-slurm gives the same data as a local run, and every job
is on record in sacct."""

from __future__ import annotations

import os
import re
import subprocess
import time

import h5py
import numpy as np
import pytest

from conftest import copy_workflow, run_snakemake

# Chapter 4's expert data at the smoke sizes: two shard jobs. The profile groups shards by
# four into one SLURM job; on this 2-core node a group of four 1-CPU jobs would never
# fit, so the test groups them by two: one SLURM job.
TARGETS = [f"results/ch4/data/partial/expert/shard{shard}.hdf5" for shard in (0, 1)]


def _datasets(path) -> dict[str, np.ndarray]:
    out = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda name, node: out.__setitem__(name, node[()]) if isinstance(node, h5py.Dataset) else None)
    return out


def _timed(*args, cwd, env_extra=None, timeout=600):
    started = time.perf_counter()
    result = run_snakemake(*args, cwd=cwd, timeout=timeout, env_extra=env_extra)
    return result, time.perf_counter() - started


@pytest.fixture(scope="module")
def runs(slurm, tmp_path_factory):
    local_root = copy_workflow(tmp_path_factory.mktemp("local"))
    slurm_root = copy_workflow(tmp_path_factory.mktemp("slurm-run"))
    local, local_s = _timed("--cores", "2", "--configfile", "config/smoke.yaml", "--", *TARGETS, cwd=local_root)
    assert local.returncode == 0, local.stdout[-4000:]
    through_slurm, slurm_s = _timed(
        "--workflow-profile",
        "profiles/slurm",
        "--configfile",
        "config/smoke.yaml",
        # No slurmdbd here: squeue reports the jobs' states (the cluster keeps finished
        # jobs for an hour), and the first check comes after seconds, not 40 s.
        "--slurm-status-command",
        "squeue",
        "--slurm-init-seconds-before-status-checks",
        "2",
        "--latency-wait",
        "10",
        "--group-components",
        "ch4_data=2",
        "--",
        *TARGETS,
        cwd=slurm_root,
        env_extra=slurm,
    )
    print(f"tiny target: {local_s:.1f} s locally, {slurm_s:.1f} s through SLURM")
    return local_root, slurm_root, through_slurm, slurm


def test_a_chapter_target_runs_through_slurm_as_it_runs_locally(runs):
    local_root, slurm_root, result, _ = runs
    assert result.returncode == 0, result.stdout[-6000:]
    assert "has been submitted with SLURM jobid" in result.stdout, result.stdout[-3000:]
    for target in TARGETS:
        here, there = _datasets(local_root / target), _datasets(slurm_root / target)
        assert sorted(here) == sorted(there) and here, target
        for name in here:
            np.testing.assert_array_equal(here[name], there[name], err_msg=f"{target}:{name}")
    # The rule's own log, as a local run writes it.
    assert (slurm_root / "results/logs/ch4_generate/partial-expert-shard0.log").is_file()


def test_every_submitted_job_is_on_record_in_sacct(runs):
    _, _, result, env = runs
    job_ids = sorted(set(re.findall(r"has been submitted with SLURM jobid (\d+)", result.stdout)))
    assert job_ids, result.stdout[-3000:]
    # Two shard jobs, grouped: fewer SLURM jobs than Snakemake jobs.
    assert len(job_ids) < len(TARGETS), job_ids
    # sacct without slurmdbd reads the job-completion records (JobCompType=jobcomp/filetxt).
    record = subprocess.run(
        ["sacct", "--completion", "-n", "-P", "-o", "JobID,State", "-j", ",".join(job_ids)],
        capture_output=True,
        text=True,
        env={**os.environ, **env},
        check=True,
    ).stdout
    states = dict(line.split("|")[:2] for line in record.splitlines() if line.strip())
    assert {job: states.get(job) for job in job_ids} == {job: "COMPLETED" for job in job_ids}, record
