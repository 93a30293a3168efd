"""The download path: robomimic's registry, a file:// mirror, the cache, corrupt and missing files, offline."""

from __future__ import annotations

import h5py
import pytest

from reap.ch7a.download import DownloadError, cache_path, fetch, registry_url
from reap.core.hdf5 import DatasetError

from .specs import raw_file


def test_the_urls_come_from_robomimics_registry():
    for task, name in (("lift", "lift"), ("can", "can"), ("square", "square")):
        url = registry_url(task)
        assert url.startswith("http://downloads.cs.stanford.edu/") and f"/{name}/ph/" in url and url.endswith(".hdf5")


def test_a_download_is_checked_cached_and_reused(tmp_path):
    served = raw_file(tmp_path / "demo_v141.hdf5")
    url = served.as_uri()
    got = fetch("lift", tmp_path / "cache", url=url)
    assert got == cache_path(tmp_path / "cache", "lift", url) and got.read_bytes() == served.read_bytes()
    assert (got.parent / "demo_v141.hdf5.sha256").exists()
    served.unlink()  # the second call must not download
    assert fetch("lift", tmp_path / "cache", url=url) == got
    assert sorted(p.name for p in got.parent.iterdir()) == ["demo_v141.hdf5", "demo_v141.hdf5.sha256"]


def test_a_corrupt_download_is_named_and_not_cached(tmp_path):
    served = tmp_path / "demo_v141.hdf5"
    served.write_bytes(b"<html>proxy error</html>" * 40)
    with pytest.raises(DatasetError, match=r"demo_v141\.hdf5.*unusable, nothing was cached"):
        fetch("lift", tmp_path / "cache", url=served.as_uri())
    assert not any((tmp_path / "cache").rglob("*.hdf5*"))


def test_a_download_with_the_wrong_hash_is_refused(tmp_path):
    url = raw_file(tmp_path / "demo_v141.hdf5").as_uri()
    with pytest.raises(DatasetError, match="is not the expected"):
        fetch("lift", tmp_path / "cache", url=url, expected_sha256="0" * 64)
    assert not any((tmp_path / "cache").rglob("*.hdf5"))


def test_a_cached_file_that_changed_is_named(tmp_path):
    url = raw_file(tmp_path / "demo_v141.hdf5").as_uri()
    got = fetch("lift", tmp_path / "cache", url=url)
    with h5py.File(got, "a") as f:
        f["data"].attrs["tampered"] = 1
    with pytest.raises(DatasetError, match="changed since it was downloaded"):
        fetch("lift", tmp_path / "cache", url=url)


def test_a_missing_file_names_the_url_the_target_and_the_ways_out(tmp_path):
    url = (tmp_path / "nowhere" / "demo_v141.hdf5").as_uri()
    with pytest.raises(DownloadError) as error:
        fetch("lift", tmp_path / "cache", url=url)
    text = str(error.value)
    assert url in text and str(cache_path(tmp_path / "cache", "lift", url)) in text
    assert "place the file there by hand" in text and "ch7a.data.source: generate" in text


def test_offline_the_registry_download_fails_at_once_with_the_same_message(tmp_path):
    url = "http://downloads.invalid/rt_benchmark/lift/ph/demo_v141.hdf5"  # .invalid never resolves
    with pytest.raises(DownloadError, match="ch7a.data.source: generate"):
        fetch("lift", tmp_path / "cache", url=url)
    assert not any((tmp_path / "cache").rglob("*.hdf5"))


def test_the_source_command_links_the_cached_download_into_results(tmp_path):
    from reap.cli import main

    url = raw_file(tmp_path / "demo_v141.hdf5").as_uri()
    out = tmp_path / "results" / "lift" / "raw.hdf5"
    argv = ["ch7a-source", "--task", "lift", "--source", "download", "--cache-dir", str(tmp_path / "cache")]
    main([*argv, "--url", url, "--demos", "5", "--seed", "0", "--out", str(out)])
    cached = cache_path(tmp_path / "cache", "lift", url)
    assert out.read_bytes() == cached.read_bytes()
    assert out.stat().st_ino == cached.stat().st_ino  # a hard link: no second copy
    out.unlink()  # rm -r results/ keeps the cache
    assert cached.exists()
