"""Checks of an image pipeline's network spec (encoder and head) before any job runs.

Chapters 7a and 7b build their networks from config entries such as
``{encoder: {type: resnet18, norm: group, width: 16}, head: {type: diffusion, ...}}``;
every key past ``type`` is a constructor argument.  A misspelt key would otherwise fail
only inside a training job, hours into a run, so the config check names it up front.

The check runs each time Snakemake reads the workflow, so it reads the constructors'
parameters from their source files (``ast``) instead of importing the classes, and with
them torch.
"""

from __future__ import annotations

import ast
import functools
from collections.abc import Mapping
from pathlib import Path

from reap.core.nn.diffusion_settings import setting_errors as diffusion_setting_errors

# set by the pipeline from the data and the seed, never by the config
FIXED_ARGUMENTS = {"image_size", "in_channels", "in_dim", "action_dim", "seed", "self"}
# what a part's ``type`` builds: (module, class)
NETWORKS = {
    "encoder": {"resnet18": ("reap.core.nn.resnet", "ResNet18Encoder"), "repl": ("reap.core.nn.repl", "RePLModule")},
    "head": {
        "bet": ("reap.core.nn.heads.bet", "BeTHead"),
        "diffusion": ("reap.core.nn.heads.diffusion", "DiffusionHead"),
    },
}


@functools.cache
def constructor_parameters(module: str, name: str) -> frozenset[str]:
    """The parameter names of ``module.name.__init__``, read from the module's source file
    (a module of this package: reap.<...>)."""
    root, *parts = module.split(".")
    if root != "reap":
        raise ValueError(f"{module}: only reap's own modules are read from source")
    path = Path(__file__).resolve().parents[2].joinpath(*parts).with_suffix(".py")
    tree = ast.parse(path.read_text(), filename=str(path))
    cls = next((n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == name), None)
    init = next((n for n in (cls.body if cls else []) if isinstance(n, ast.FunctionDef) and n.name == "__init__"), None)
    if init is None:
        raise LookupError(f"{path}: no class {name} with its own __init__")
    args = init.args
    return frozenset(a.arg for a in (*args.posonlyargs, *args.args, *args.kwonlyargs))


def network_spec_errors(where: str, entry: Mapping) -> list[str]:
    """Keys of ``entry``'s encoder and head that their classes do not take, and a diffusion
    head's bad settings, each named from ``where`` (e.g. ``ch7b.pipelines.DP``).  The
    schema has already checked the types and named an unknown ``type``."""
    errors = []
    for part, kinds in NETWORKS.items():
        spec = (entry or {}).get(part) or {}
        network = kinds.get(spec.get("type"))
        if network is None:
            continue
        accepted = set(constructor_parameters(*network)) - FIXED_ARGUMENTS
        for key in sorted(set(spec) - {"type"} - accepted):
            errors.append(f"{where}.{part}.{key}: not a parameter of {spec['type']} ({', '.join(sorted(accepted))})")
        if part == "head" and spec.get("type") == "diffusion":
            errors += [f"{where}.head.{e}" for e in diffusion_setting_errors(spec)]
    return errors
