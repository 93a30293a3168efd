"""The device check (`reap device-check`, `bash .ci/gpu`): its harness can pass and fail, every
chapter's case trains on the shapes its profile gives, the bundle trained on a device replays
on the CPU runner, and `.ci/gpu` says it skipped where torch sees no GPU.  On the CPU here; the
same code runs on a GPU where one is present."""

import os
import subprocess
import sys
import time

import pytest
import torch

from reap import chapters
from reap.core.device_check import TrainingCase, check_training, render

from conftest import REPO, profile_config

pytestmark = pytest.mark.usefixtures("one_torch_thread")
CPU = torch.device("cpu")


def _linear_case(seeded: bool = True) -> TrainingCase:
    def build():
        if not seeded:  # weights that differ between two builds: what a nondeterministic device does
            torch.manual_seed(time.perf_counter_ns())
        model = torch.nn.Linear(4, 2)
        batch = {"x": torch.rand(8, 4), "y": torch.rand(8, 2)}
        return model, batch, lambda m, b: (m(b["x"]) - b["y"]).pow(2).mean()

    return TrainingCase("linear", build, batch_size=8, optimiser="adam", lr=1e-2)


def test_a_seeded_case_repeats_and_passes():
    result = check_training(_linear_case(), CPU, steps=3, seconds=0.05)
    assert result["ok"] and result["repeats"] and result["finite"]
    assert len(result["losses"]) == 3 and result["losses"][2] < result["losses"][0]  # it trains
    assert result["repeat_weights_max_difference"] == pytest.approx(0.0, abs=0.0)
    assert result["train_samples_per_s"] > 0 and result["peak_memory_mib"] is None and result["parameters"] == 10


def test_a_case_that_does_not_repeat_fails_and_the_table_says_so():
    result = check_training(_linear_case(seeded=False), CPU, steps=2, seconds=0.01)
    assert not result["repeats"] and not result["ok"] and result["repeat_weights_max_difference"] > 0
    text = render({"device": "cpu", "profile": "p", "steps": 2, "training": [result], "bundle": None, "ok": False})
    assert "**no** (weights differ by" in text and text.rstrip().endswith("**Failed.**")


def test_a_non_finite_loss_fails():
    def build():
        model = torch.nn.Linear(2, 1)
        return model, torch.ones(4, 2), lambda m, b: m(b).sum() * float("inf")

    result = check_training(TrainingCase("inf", build, batch_size=4), CPU, steps=1, seconds=0.01)
    assert not result["finite"] and not result["ok"]


def test_every_chapter_has_a_case_whose_batch_its_model_takes():
    """One loss per chapter's case, built from the smoke profile as the check builds the paper's."""
    cases = chapters.training_cases(profile_config("smoke"))
    assert [case.name.split()[0] for case in cases] == list(chapters.CHAPTERS)
    for case in cases:
        torch.manual_seed(0)
        model, batch, loss_of = case.build()
        with torch.no_grad():
            loss = loss_of(model, batch)
        assert loss.ndim == 0 and torch.isfinite(loss), case.name


def test_the_paper_profile_names_a_case_per_chapter():
    """The GPU check's profile: each chapter's case is found without building a network."""
    names = [case.name for case in chapters.training_cases(profile_config("paper"))]
    assert names == [
        "ch4 expert_only-partial-gray",
        "ch5 ConvDP",
        "ch6 vq-rec",
        "ch7a ModifiedDP",
        "ch7b ModifiedDP/coords",
    ]


def test_a_model_trained_on_the_device_bundles_and_replays_on_the_cpu_runner(tmp_path):
    from reap.bundle.device_check import bundle_replay

    result = bundle_replay(profile_config("smoke"), CPU, steps=1, workdir=tmp_path)
    assert result["ok"] and result["policy_id"] == "ch5/ConvVQDense/seed0" and result["observations"] > 0
    assert (tmp_path / "bundle" / "manifest.json").is_file()


def test_ci_gpu_skips_where_torch_sees_no_gpu():
    env = {**os.environ, "CUDA_VISIBLE_DEVICES": "", "PYTHON": sys.executable}
    done = subprocess.run(
        ["bash", str(REPO / ".ci" / "gpu")], cwd=REPO, env=env, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert "skipped: no GPU" in done.stdout
