"""Where a chapter-7a dataset came from: its ``data_source`` record, and ``auto``'s kept choice.

Table 7.1's rows are only comparable with the thesis's when their demonstrations are
robomimic's proficient-human ones; scripted demonstrations (``generate``) are another
dataset.  So the source travels with the data:

* a generated raw file carries ``data.attrs["data_source"]`` (JSON)::

      {"kind": "generated", "task", "seed", "demos", "attempts"}

* a downloaded raw file is robomimic's own bytes (``results/`` holds a hard link to the
  cache), so its record sits beside it, ``raw.hdf5.source.json``::

      {"kind": "download", "url", "sha256"}

  and is believed only while ``sha256`` is the raw file's;
* ``reap.ch7a.observations`` copies the raw file's record, with the number of
  demonstrations it converted, into the observation file's ``data_source`` attribute,
  which training (train_metrics.json, the MLflow run) and evaluation (eval.json) read.

``ch7a.data.source: auto`` probes robomimic's server once per task: its choice is kept in
``<cache_dir>/<task>/auto_source.json`` as soon as that task's raw file exists, and later
runs read it instead of probing again (a cached download counts as reachable).  Delete
the file to let ``auto`` choose again.
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping
from pathlib import Path

import h5py

from reap.core.io import atomic_write_text, file_digest

DATA_SOURCE_ATTR = "data_source"
KINDS = ("download", "generated")
AUTO_CHOICE = "auto_source.json"
SOURCES = ("download", "generate")  # ch7a.data.source's concrete values


def generated_record(task: str, seed: int, demos: int, attempts: int) -> dict:
    return {"kind": "generated", "task": task, "seed": int(seed), "demos": int(demos), "attempts": int(attempts)}


def download_record(url: str | None, sha256: str) -> dict:
    return {"kind": "download", "url": url, "sha256": sha256}


def sidecar_path(raw_path: str | Path) -> Path:
    raw_path = Path(raw_path)
    return raw_path.with_name(raw_path.name + ".source.json")


def write_sidecar(raw_path: str | Path, record: Mapping) -> Path:
    """``record`` beside the raw file ``raw_path``, written atomically."""
    path = sidecar_path(raw_path)
    atomic_write_text(path, json.dumps(dict(record), indent=2, sort_keys=True) + "\n")
    return path


def _attr_record(group: h5py.Group) -> dict | None:
    text = group.attrs.get(DATA_SOURCE_ATTR)
    if text is None:
        return None
    return json.loads(text.decode() if isinstance(text, bytes) else str(text))


def raw_source(path: str | Path, f: h5py.File) -> dict:
    """The record of the open raw file ``f``: its own attribute (generated), else the
    sidecar whose sha256 is this file's (downloaded), else what the file itself says: a
    generated file written before the record existed, or robomimic's layout of unknown
    origin (``url`` None) with the file's sha256."""
    data = f["data"]
    record = _attr_record(data)
    if record is not None:
        return record
    if str(data.attrs.get("source", "")) == "generated":
        return {"kind": "generated", "attempts": int(data.attrs.get("expert_attempts", 0)) or None}
    digest = file_digest(path)
    sidecar = sidecar_path(path)
    if sidecar.is_file():
        recorded = json.loads(sidecar.read_text())
        if recorded.get("sha256") == digest:
            return recorded
    return download_record(None, digest)


def data_source(path: str | Path) -> dict:
    """The ``data_source`` record of an observation (or generated raw) file; for a file
    written before the record existed, the kind its ``source`` attribute names."""
    with h5py.File(path, "r") as f:
        data = f["data"]
        record = _attr_record(data)
        if record is not None:
            return record
        return {"kind": "generated" if str(data.attrs.get("source", "")) == "generated" else "download"}


def describe(record: Mapping | None) -> str:
    """What a record's data are, in words: for Table 7.1's footnote and the logs."""
    if not record:
        return "a source the evaluations did not record"
    count = f"{record['demos']} " if record.get("demos") else ""
    if record.get("kind") == "download":
        url = f" from {record['url']}" if record.get("url") else ""
        sha = f", sha256 {record['sha256'][:12]}…" if record.get("sha256") else ""
        of = f"{count}of " if count else ""
        return f"{of}robomimic's proficient-human demonstrations (downloaded{url}{sha})"
    seed = f", seed {record['seed']}" if record.get("seed") is not None else ""
    return f"{count}scripted demonstrations recorded in robosuite (reap's experts{seed}), not robomimic's human data"


# ---------------------------------------------------------------- auto's choice ----------


def choice_path(cache_dir: str | Path, task: str) -> Path:
    return Path(cache_dir) / task / AUTO_CHOICE


def recorded_choice(cache_dir: str | Path, task: str) -> dict | None:
    """``auto``'s kept choice for ``task`` ({"source", "url", "reason", "decided"}), if any."""
    path = choice_path(cache_dir, task)
    if not path.is_file():
        return None
    choice = json.loads(path.read_text())
    if choice.get("source") not in SOURCES:
        raise ValueError(f"{path}: source {choice.get('source')!r} is not one of {SOURCES}; delete the file")
    return choice


def record_choice(cache_dir: str | Path, task: str, source: str, url: str, reason: str) -> Path:
    """Keep ``auto``'s choice for ``task`` (atomically), so no later run probes again."""
    if source not in SOURCES:
        raise ValueError(f"source must be one of {SOURCES}, got {source!r}")
    path = choice_path(cache_dir, task)
    choice = {"source": source, "url": url, "reason": reason, "decided": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    atomic_write_text(path, json.dumps(choice, indent=2, sort_keys=True) + "\n")
    return path
