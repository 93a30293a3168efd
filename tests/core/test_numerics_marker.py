"""Exact float comparisons are either the same computation twice or rerun on a second
instruction set: a test file that runs torch kernels and compares their results exactly is
marked ``numerics`` (.ci/run reruns those under narrower oneDNN/ATen kernels), or named
below as comparing only repeated computations (same code, shapes and seed on both sides,
so any instruction set gives both sides the same bits)."""

import re
from pathlib import Path

TESTS = Path(__file__).resolve().parents[1]
EXACT = re.compile(r"torch\.equal\(|assert_array_equal\(|np\.array_equal\(|assert_equal\(")
USES_TORCH = re.compile(r"^\s*(import torch|from torch)|reap\.(ch\w+\.models|core\.nn)", re.MULTILINE)
MARKED = re.compile(r"pytest\.mark\.numerics")

# Whole trainings, rollouts or workflow runs repeated with the same seed and compared: each
# side is the same computation, and these are the suite's slowest files.
REPEATS_ONLY = {
    "ch4/test_determinism.py": "two trainings and rollouts with one seed",
    "ch5/test_eval.py": "trial 0's trace against the expert trace of the same trial",
    "ch5/test_probe.py": "features and trajectories recorded twice by the same code, the probe run twice with one seed",
    "ch5/test_train.py": "two trainings with one seed",
    "ch6/test_train.py": "two trainings with one seed",
    "ch7a/test_eval.py": "noise generators restarted twice from one seed, and rollouts repeated with it",
    "ch7a/test_policy.py": "two trainings with one seed, acting on the same frames",
    "ch7b/test_pipeline.py": "rollouts repeated with the same seed, with and without the figure's plans",
    "workflow/test_workflow.py": "a checkpoint retrained by the same job",
}


def test_exact_comparisons_of_torch_results_are_rerun_on_a_second_instruction_set_or_are_repeats():
    unmarked = []
    for path in sorted(TESTS.rglob("test_*.py")):
        text = path.read_text(encoding="utf-8")
        name = path.relative_to(TESTS).as_posix()
        if EXACT.search(text) and USES_TORCH.search(text) and not MARKED.search(text) and name not in REPEATS_ONLY:
            unmarked.append(name)
    assert not unmarked, (
        f"{unmarked}: mark them numerics (pytestmark = pytest.mark.numerics), or, if every exact "
        "comparison in them is the same computation twice, name them in REPEATS_ONLY"
    )


def test_the_repeats_named_exist_and_compare_exactly():
    for name in REPEATS_ONLY:
        text = (TESTS / name).read_text(encoding="utf-8")
        assert EXACT.search(text) and not MARKED.search(text), name
