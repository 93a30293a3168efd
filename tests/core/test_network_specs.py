"""The network spec check reads constructor parameters from source, without importing torch."""

from __future__ import annotations

import importlib
import inspect
import subprocess
import sys

import pytest

from reap.core.nn.specs import NETWORKS, constructor_parameters, network_spec_errors


@pytest.mark.parametrize("network", [n for kinds in NETWORKS.values() for n in kinds.values()], ids=str)
def test_the_parameters_read_from_source_are_the_constructors_own(network):
    module, name = network
    cls = getattr(importlib.import_module(module), name)
    assert constructor_parameters(module, name) == set(inspect.signature(cls.__init__).parameters)


def test_a_misspelt_key_is_named_and_the_check_imports_no_torch():
    code = (
        "import sys; from reap.core.nn.specs import network_spec_errors as f; "
        "print(f('ch7a.pipelines.DP', {'encoder': {'type': 'resnet18', 'widht': 16}})); print('torch' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.splitlines()
    assert out[0].startswith("['ch7a.pipelines.DP.encoder.widht: not a parameter of resnet18") and out[1] == "False"
    assert network_spec_errors("x", {"head": {"type": "bet", "n_bins": 8}}) == []
