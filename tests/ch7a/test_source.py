"""Where chapter 7a's data came from: auto's kept choice, the download's timeout and digest,
and the data_source record that the observations, training, evaluation and Table 7.1 carry."""

from __future__ import annotations

import contextlib
import json
import socket
import threading
import time
from pathlib import Path

import h5py
import pytest
import yaml

from reap.ch7a import download
from reap.ch7a.analysis import make_table
from reap.ch7a.download import DownloadError, cache_path, fetch
from reap.ch7a.source import choice_path, data_source, raw_source, sidecar_path
from reap.cli import main

from .specs import PIPELINES, TRAIN, raw_file


def _source(tmp_path, source, url, out="raw.hdf5"):
    argv = ["ch7a-source", "--task", "lift", "--source", source, "--cache-dir", str(tmp_path / "cache")]
    main([*argv, "--url", url, "--demos", "1", "--seed", "3", "--out", str(tmp_path / "results" / out)])
    return tmp_path / "results" / out


def _fake_generate(calls):
    def generate_raw(task, n_demos, seed, out):
        calls.append(out)
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        raw_file(out)
        with h5py.File(out, "a") as f:
            f["data"].attrs["source"] = "generated"
        return {"demos": n_demos, "attempts": n_demos, "mean_length": 3.0}

    return generate_raw


def test_auto_decides_once_per_task_and_later_runs_keep_its_choice(tmp_path, monkeypatch):
    import reap.ch7a.generate

    calls = []
    monkeypatch.setattr(reap.ch7a.generate, "generate_raw", _fake_generate(calls))
    served = raw_file(tmp_path / "demo_v141.hdf5")
    url = served.as_uri()
    monkeypatch.setattr(download, "is_reachable", lambda url, timeout=5.0: False)  # offline at first
    _source(tmp_path, "auto", url)
    choice = json.loads(choice_path(tmp_path / "cache", "lift").read_text())
    assert choice["source"] == "generate" and len(calls) == 1
    monkeypatch.setattr(download, "is_reachable", lambda url, timeout=5.0: True)  # the network is back
    _source(tmp_path, "auto", url, out="again.hdf5")
    assert len(calls) == 2 and not cache_path(tmp_path / "cache", "lift", url).exists()  # still generated

    # a first choice of download is kept too: offline later, it fails naming the kept choice
    # instead of quietly generating other data
    choice_path(tmp_path / "cache", "lift").unlink()
    _source(tmp_path, "auto", url, out="downloaded.hdf5")
    assert json.loads(choice_path(tmp_path / "cache", "lift").read_text())["source"] == "download"
    monkeypatch.setattr(download, "is_reachable", lambda url, timeout=5.0: pytest.fail("probed again"))
    _source(tmp_path, "auto", url, out="from_cache.hdf5")  # the cache, without a probe
    cache_path(tmp_path / "cache", "lift", url).unlink()
    served.unlink()
    with pytest.raises(DownloadError, match="auto chose download earlier"):
        _source(tmp_path, "auto", url, out="offline.hdf5")
    assert len(calls) == 2


def test_a_download_records_its_url_and_sha256_beside_theraw_file(tmp_path):
    url = raw_file(tmp_path / "demo_v141.hdf5").as_uri()
    raw = _source(tmp_path, "download", url)
    digest = download.sha256(raw)
    assert json.loads(sidecar_path(raw).read_text()) == {"kind": "download", "url": url, "sha256": digest}
    with h5py.File(raw) as f:
        assert raw_source(raw, f) == {"kind": "download", "url": url, "sha256": digest}
    other = raw_file(tmp_path / "other.hdf5")  # bytes the record does not describe
    with h5py.File(other, "a") as f:
        f["data/demo_0/actions"][0, 0] = 1.0
    sidecar_path(other).write_text(sidecar_path(raw).read_text())
    with h5py.File(other) as f:
        assert raw_source(other, f) == {"kind": "download", "url": None, "sha256": download.sha256(other)}


class _StalledServer:
    """A TCP server that accepts a request and never answers it."""

    def __enter__(self):
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(1)
        self.conns = []
        threading.Thread(target=self._accept, daemon=True).start()
        return f"http://127.0.0.1:{self.sock.getsockname()[1]}/rt_benchmark/lift/ph/demo_v141.hdf5"

    def _accept(self):
        try:
            conn, _ = self.sock.accept()
            self.conns.append(conn)
        except OSError:
            pass

    def __exit__(self, *exc):
        for conn in self.conns:
            conn.close()
        self.sock.close()


def test_a_stalled_download_gives_up_after_its_timeout(tmp_path):
    with _StalledServer() as url:
        started = time.monotonic()
        with pytest.raises(DownloadError, match="ch7a.data.source: generate"):
            fetch("lift", tmp_path / "cache", url=url, timeout=0.5)
        assert time.monotonic() - started < 10
    assert not any((tmp_path / "cache").rglob("*.hdf5*"))


def test_the_digest_is_in_place_before_the_download_is(tmp_path, monkeypatch):
    url = raw_file(tmp_path / "demo_v141.hdf5").as_uri()
    target = cache_path(tmp_path / "cache", "lift", url)
    seen, written = [], []
    real_replace, real_write = download.os.replace, download.atomic_write_text

    def replace(src, dst):
        seen.append((str(dst), download.digest_path(target).exists()))
        return real_replace(src, dst)

    monkeypatch.setattr(download.os, "replace", replace)
    monkeypatch.setattr(download, "atomic_write_text", lambda p, t: (written.append(str(p)), real_write(p, t)))
    fetch("lift", tmp_path / "cache", url=url)
    assert (str(target), True) in seen and written == [str(download.digest_path(target))]


def _eval(path, task, pipeline, source):
    record = {
        "chapter": "ch7a", "task": task, "pipeline": pipeline, "variant": f"{task}/{pipeline}", "seed": 0,
        "episode_seed": 5, "successes": [1, 0], "success_rate": 0.5, "initial_state_sha256": ["a", "b"],
        "inference_ms_mean": 1.0, "data_source": source,
    }  # fmt: skip
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record))
    return path


GENERATED = {"kind": "generated", "task": "lift", "seed": 7000, "demos": 2, "attempts": 2}
DOWNLOADED = {"kind": "download", "url": "http://example.org/lift/ph/demo_v141.hdf5", "sha256": "ab" * 32, "demos": 200}


def test_table_7_1_states_where_its_rows_data_came_from(tmp_path):
    paths = [_eval(tmp_path / f"{p}.json", "lift", p, GENERATED) for p in ("BeT", "ModifiedBeT")]
    make_table(paths, tmp_path / "t.csv", tmp_path / "t.md", tasks=["lift"])
    md = (tmp_path / "t.md").read_text()
    assert "Reproduced rows' data: 2 scripted demonstrations recorded in robosuite" in md
    assert "seed 7000), not robomimic's human data." in md
    paths = [_eval(tmp_path / f"d{p}.json", "lift", p, DOWNLOADED) for p in ("BeT", "ModifiedBeT")]
    paths.append(_eval(tmp_path / "can.json", "can", "BeT", {**GENERATED, "task": "can"}))
    make_table(paths, tmp_path / "t.csv", tmp_path / "t.md", tasks=["lift", "can"])
    md = (tmp_path / "t.md").read_text()
    assert "Lift, 200 of robomimic's proficient-human demonstrations (downloaded from http://example.org/" in md
    assert "Can, 2 scripted demonstrations" in md and "different kinds" in md


def test_table_7_1_refuses_rows_of_one_task_from_different_data(tmp_path):
    paths = [
        _eval(tmp_path / "a.json", "lift", "BeT", DOWNLOADED),
        _eval(tmp_path / "b.json", "lift", "ModifiedBeT", GENERATED),
    ]
    with pytest.raises(ValueError, match="different demonstrations"):
        make_table(paths, tmp_path / "t.csv", tmp_path / "t.md")


class _Runs:
    """Stands in for MLflow: the params and tags each run was given."""

    def __init__(self):
        self.logged = {}

    def __call__(self, track, **kwargs):
        from reap.core.tracking.mlflow_run import NoRun

        run, tags = NoRun({"mlflow_run_id": None}), {}
        run.set_tags = tags.update
        self.logged[kwargs["job"]] = (kwargs["params"], tags)
        return contextlib.nullcontext(run)


def test_training_and_evaluation_records_carry_the_observations_data_source(obs_file, tmp_path, monkeypatch):
    import reap.ch7a.evaluate
    import reap.ch7a.train
    import reap.core.train.job

    runs = _Runs()
    monkeypatch.setattr(reap.core.train.job, "maybe_tracked_run", runs)  # where every training opens its run
    monkeypatch.setattr(reap.ch7a.evaluate, "maybe_tracked_run", runs)
    source = data_source(obs_file)
    assert {k: v for k, v in source.items() if k != "attempts"} == {
        "kind": "generated", "task": "lift", "seed": 21, "demos": 2
    } and source["attempts"] >= 2  # fmt: skip
    spec = {"model": PIPELINES["BeT"], "train": {**TRAIN, "epochs": 0}}  # a checkpoint is all evaluation needs
    reap.ch7a.train.train_ch7a_pipeline("lift", "BeT", spec, obs_file, 0, tmp_path)
    reap.ch7a.evaluate.evaluate_ch7a(
        tmp_path / "model.pt", obs_file, tmp_path / "eval.json", tmp_path / "trace.npz", episodes=1,
        episode_seed=5, horizon=1,
    )  # fmt: skip
    metrics = json.loads((tmp_path / "train_metrics.json").read_text())
    written = json.loads((tmp_path / "eval.json").read_text())
    assert metrics["data_source"] == written["data_source"] == source and written["device"] == "cpu"
    for job in ("train", "evaluate"):
        params, tags = runs.logged[job]
        assert params["data_source"] == source and tags == {"data_source": "generated"}, job


def test_the_smoke_profile_never_touches_the_network(repo):
    smoke = yaml.safe_load((repo / "config" / "smoke.yaml").read_text())
    assert smoke["ch7a"]["data"]["source"] == "generate"
