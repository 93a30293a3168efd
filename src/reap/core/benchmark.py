"""The benchmark harness: speed figures measured and reported, never asserted in tests.

Every figure is the median over repeated timed windows after a warm-up.  Machines (and
these shared ones especially) are noisy, so each wrapped operation is also timed beside a
bare baseline doing the same essential work in the same run (an env step against the
simulator calls it makes, a training loop against a bare forward/backward/step loop), and
reported as their ratio: a slow wrapper shows up on any machine.

Chapters contribute cases: callables ``case(seconds, threads) -> dict`` of figures.
"""

from __future__ import annotations

import json
import platform
import statistics
import time
from collections.abc import Callable, Sequence

import numpy as np

from reap.core.io import atomic_write_text

Case = Callable[[float, int], dict]


def measure_rate(work: Callable[[], int], seconds: float, repeats: int = 3) -> float:
    """Median of `repeats` windows of (units of work done) / (seconds spent); one warm-up call."""
    work()
    rates = []
    for _ in range(repeats):
        done, started = 0, time.perf_counter()
        while time.perf_counter() - started < seconds / repeats:
            done += work()
        rates.append(done / (time.perf_counter() - started))
    return statistics.median(rates)


def latency_ms(call: Callable[[], object], seconds: float, warmup: int = 20) -> dict[str, float]:
    """Median and 95th percentile of one call's wall time (ms) over `seconds`."""
    for _ in range(warmup):
        call()
    latencies = []
    deadline = time.perf_counter() + seconds
    while time.perf_counter() < deadline or len(latencies) < 5:
        started = time.perf_counter()
        call()
        latencies.append((time.perf_counter() - started) * 1000)
    return {"median": statistics.median(latencies), "p95": float(np.percentile(latencies, 95))}


def against_bare(name: str, unit: str, wrapped: Callable[[], int], bare: Callable[[], int], seconds: float) -> dict:
    """Rates of `wrapped` and of its `bare` baseline, and the slowdown bare/wrapped (1 = no overhead).

    The two are measured in alternating windows so that a change in machine load hits both.
    """
    wrapped_rates, bare_rates = [], []
    for _ in range(3):
        wrapped_rates.append(measure_rate(wrapped, seconds / 6, repeats=1))
        bare_rates.append(measure_rate(bare, seconds / 6, repeats=1))
    w, b = statistics.median(wrapped_rates), statistics.median(bare_rates)
    return {f"{name}_{unit}_per_s": w, f"{name}_bare_{unit}_per_s": b, f"{name}_slowdown_vs_bare": b / w}


def machine_facts(threads: int) -> dict:
    import torch

    return {
        "python": platform.python_version(),
        "processor": platform.processor() or platform.machine(),
        "torch": torch.__version__,
        "torch_threads": threads,
        # The cases time CPU inference (what a robot's controller runs); a GPU, when torch
        # sees one, is named so figures from different machines are not confused.
        "device": "cpu",
        "gpu_seen": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None,
    }


def _fresh_process_walls_ms(command: Sequence[str], seconds: float) -> list[float]:
    """Wall times of ``command`` run again and again in fresh processes, for at least
    ``seconds`` and at least three times."""
    import subprocess

    walls = []
    deadline = time.perf_counter() + seconds
    while time.perf_counter() < deadline or len(walls) < 3:
        started = time.perf_counter()
        subprocess.run(command, check=True, stdout=subprocess.DEVNULL, stdin=subprocess.DEVNULL)
        walls.append((time.perf_counter() - started) * 1000)
    return walls


def cli_startup_figures(seconds: float, threads: int) -> dict:
    """Wall time of `reap --help` in a fresh interpreter: what every Snakemake job pays before
    its work starts (imports the job does not need belong behind the subcommand that does)."""
    import sys

    walls = _fresh_process_walls_ms([sys.executable, "-m", "reap.cli", "--help"], seconds)
    return {"cli_help_wall_ms_median": statistics.median(walls), "cli_help_wall_ms_min": min(walls)}


# What a job process pays before its first step of work, part by part, each measured in a
# fresh interpreter (cumulative: each part includes the ones above it).  Every training and
# evaluation job pays torch and opening the run's MLflow store (an existing database, as
# every job but the first finds it); a training job also the optimiser's first
# construction, which imports torch._dynamo.  ``{db}`` is that database.
_OPEN_STORE = (
    "from mlflow.store.tracking.sqlalchemy_store import SqlAlchemyStore; SqlAlchemyStore('sqlite:///{db}', '{art}')"
)
FIXED_COSTS = {
    "python": "pass",
    "torch": "import torch",
    "torch_optimiser": "import torch; torch.optim.Adam([torch.zeros(1, requires_grad=True)])",
    "mlflow": "import mlflow",
    "mlflow_store": _OPEN_STORE,
    "training_job": "import torch, reap.ch5.train; torch.optim.Adam([torch.zeros(1, requires_grad=True)]); "
    + _OPEN_STORE,
}


def fixed_cost_figures(seconds: float, threads: int) -> dict:
    """The fixed cost of a job's process, part by part (FIXED_COSTS): the minimum wall time over
    fresh interpreters, the estimate a noisy machine disturbs least."""
    import subprocess
    import sys
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        paths = {"db": f"{tmp}/mlflow.db", "art": f"{tmp}/artifacts"}
        create = _OPEN_STORE.format(**paths)  # the tables, created once, as a run's first job does
        subprocess.run([sys.executable, "-c", create], check=True, capture_output=True)
        per_part = max(seconds / len(FIXED_COSTS), 0.1)
        return {
            f"fixed_{name}_wall_ms_min": min(
                _fresh_process_walls_ms([sys.executable, "-c", code.format(**paths)], per_part)
            )
            for name, code in FIXED_COSTS.items()
        }


CASES = (cli_startup_figures, fixed_cost_figures)


def run_benchmarks(cases: Sequence[Case], seconds: float = 3.0, out: str | None = None, threads: int = 1) -> dict:
    """Run every case, print the figures as a table, and write them as JSON to `out`."""
    results: dict = {"machine": machine_facts(threads)}
    for case in cases:
        results.update(case(seconds, threads))
    width = max(len(k) for k in results)
    for key, value in results.items():
        shown = f"{value:,.2f}" if isinstance(value, float) else value
        print(f"{key:<{width}}  {shown}")
    if out:
        atomic_write_text(out, json.dumps(results, indent=2))
    return results
