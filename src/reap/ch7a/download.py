"""robomimic's proficient-human datasets, downloaded once into a cache (the online source).

URLs come from robomimic's own registry (``robomimic.DATASET_REGISTRY``); reap adds what a
pipeline needs around them:

* a cache directory outside ``results/`` (``ch7a.data.cache_dir``), so ``rm -r results``
  does not download again;
* the transfer gives up when the server sends nothing for ``timeout`` seconds
  (robomimic's ``download_url`` has no timeout, so a stalled connection hung the job);
* the download lands in a temporary directory beside the cache entry and is moved into
  place only after it has been checked: it opens as HDF5 and has robomimic's raw layout
  (``data/demo_N/{states, actions}``, ``model_file``, ``env_args``), and its SHA-256
  matches ``expected_sha256`` where one is configured (robomimic's registry lists none);
* its SHA-256 is written beside it (atomically, before the file is moved into place), and
  a cached file whose bytes no longer match is reported by name rather than used;
* offline, the error names the URL, the file it wanted and the two ways out.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import sys
import tempfile
import urllib.error
import urllib.parse
import urllib.request
from pathlib import Path

from reap.ch7a.raw import raw_demo_names
from reap.ch7a.tasks import task as get_task
from reap.core.hdf5 import DatasetError, open_readable
from reap.core.io import atomic_write_text

DATASET_TYPE, HDF5_TYPE = "ph", "raw"
TIMEOUT_S = 60.0  # seconds without a byte from the server before a download gives up


class DownloadError(RuntimeError):
    """A dataset could not be fetched; the message says what to do instead."""


def registry_url(task: str, dataset_type: str = DATASET_TYPE, hdf5_type: str = HDF5_TYPE) -> str:
    import robomimic

    entry = robomimic.DATASET_REGISTRY[get_task(task).registry][dataset_type][hdf5_type]
    if not entry.get("url"):
        raise DownloadError(f"robomimic's registry has no {dataset_type}/{hdf5_type} download for {task!r}")
    return entry["url"]


def cache_path(cache_dir: str | Path, task: str, url: str) -> Path:
    return Path(cache_dir) / task / DATASET_TYPE / Path(urllib.parse.urlparse(url).path).name


def sha256(path: str | Path, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def check_raw_dataset(path: str | Path) -> int:
    """The number of demonstrations in a robomimic raw file; DatasetError naming it if it is not one."""
    with open_readable(path) as f:
        return len(raw_demo_names(path, f))


def is_reachable(url: str, timeout: float = 5.0) -> bool:
    """Whether ``url``'s host answers (a HEAD request), within ``timeout`` seconds."""
    request = urllib.request.Request(url, method="HEAD")
    try:
        with urllib.request.urlopen(request, timeout=timeout):
            return True
    except (urllib.error.URLError, OSError, ValueError):  # TimeoutError is an OSError
        return False


def _offline_message(url: str, target: Path, reason: str) -> str:
    return (
        f"cannot download {url} ({reason}).\n"
        f"  reap wanted it at {target}. Two ways out:\n"
        f"  - place the file there by hand (it is robomimic's raw proficient-human dataset), or\n"
        f"  - set ch7a.data.source: generate to record scripted demonstrations of the same task instead."
    )


def download(url: str, dest: Path, timeout: float = TIMEOUT_S) -> None:
    """``url`` into ``dest``, with a progress bar; every wait for the server (connecting,
    each read) is bounded by ``timeout`` seconds, so a stalled transfer fails instead of hanging."""
    from tqdm import tqdm

    with urllib.request.urlopen(url, timeout=timeout) as response, open(dest, "wb") as out:
        size = response.headers.get("Content-Length") if hasattr(response, "headers") else None
        with tqdm(total=int(size) if size else None, unit="B", unit_scale=True, desc=dest.name, file=sys.stderr) as bar:
            while block := response.read(1 << 20):
                out.write(block)
                bar.update(len(block))


def digest_path(target: Path) -> Path:
    return target.with_name(target.name + ".sha256")


def fetch(
    task: str,
    cache_dir: str | Path,
    *,
    url: str | None = None,
    expected_sha256: str | None = None,
    timeout: float = TIMEOUT_S,
) -> Path:
    """The cached raw dataset of ``task``, downloaded first if it is not there yet."""
    url = url or registry_url(task)
    target = cache_path(cache_dir, task, url)
    digest_file = digest_path(target)
    if target.exists():
        digest = sha256(target)
        recorded = digest_file.read_text().split()[0] if digest_file.exists() else None
        if expected_sha256 and digest != expected_sha256:
            raise DatasetError(target, f"cached file's SHA-256 {digest} is not the expected {expected_sha256}")
        if recorded and digest != recorded:
            raise DatasetError(
                target, f"cached file changed since it was downloaded (SHA-256 {digest}, was {recorded})"
            )
        check_raw_dataset(target)
        if recorded is None:  # placed by hand: from now on its bytes are checked too
            atomic_write_text(digest_file, f"{digest}  {target.name}\n")
        return target

    target.parent.mkdir(parents=True, exist_ok=True)
    tmpdir = Path(tempfile.mkdtemp(prefix=".download-", dir=target.parent))
    try:
        downloaded = tmpdir / target.name
        try:
            download(url, downloaded, timeout)
        except (urllib.error.URLError, OSError) as error:  # TimeoutError is an OSError
            raise DownloadError(_offline_message(url, target, str(getattr(error, "reason", error)))) from None
        try:
            check_raw_dataset(downloaded)
        except DatasetError as error:
            raise DatasetError(
                target, f"the download from {url} is unusable, nothing was cached: {error.reason}"
            ) from None
        digest = sha256(downloaded)
        if expected_sha256 and digest != expected_sha256:
            raise DatasetError(downloaded, f"SHA-256 {digest} is not the expected {expected_sha256} (from {url})")
        # the digest first: a file in the cache always has the digest it was downloaded with
        atomic_write_text(digest_file, f"{digest}  {target.name}\n")
        os.replace(downloaded, target)
        return target
    finally:
        shutil.rmtree(tmpdir, ignore_errors=True)
