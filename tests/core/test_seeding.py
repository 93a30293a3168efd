"""seed_everything: torch prefers deterministic kernels, and asking for them stays cheap."""

from __future__ import annotations

import subprocess
import sys
import textwrap

CHECK = textwrap.dedent("""
    import sys
    import torch
    {before}
    from reap.core.seeding import seed_everything
    seed_everything(3)
    assert torch.are_deterministic_algorithms_enabled()
    assert torch.is_deterministic_algorithms_warn_only_enabled()
    print("inductor loaded:", "torch._inductor" in sys.modules)
    if "torch._inductor.config" in sys.modules:
        import torch._inductor.config as inductor_config
        print("inductor deterministic:", inductor_config.deterministic)
""")


def _run(before: str = "") -> str:
    result = subprocess.run(
        [sys.executable, "-c", CHECK.format(before=before)], capture_output=True, text=True, timeout=300
    )
    assert result.returncode == 0, result.stderr[-3000:]
    return result.stdout


def test_deterministic_kernels_without_loading_the_compiler():
    # every training and evaluation job seeds: torch._inductor's import would cost it ~3 s
    assert "inductor loaded: False" in _run()


def test_a_loaded_compiler_is_told_to_be_deterministic_too():
    out = _run("import torch._inductor.config")
    assert "inductor loaded: True" in out and "inductor deterministic: True" in out
