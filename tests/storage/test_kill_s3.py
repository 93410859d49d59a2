"""SIGKILL an extraction to s3:// at several moments: nothing it leaves passes for a
complete dataset, and a rerun gives the uninterrupted run's checksums and leaves no object
that no manifest lists (no orphans)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable

import pyarrow.parquet as pq
import pytest
from s3_helpers import s3_env, upload

from paad_data import names
from paad_data.errors import DatasetError
from paad_data.storage.dataset import RemoteDataset
from paad_data.storage.session import Locations
from paad_data.store.validate import array_checksums

Keys = set[str]
Trigger = Callable[[Keys, float], bool]  # (object keys under the dataset, seconds) -> kill


def shard_state(keys: Keys) -> tuple[set[str], set[str]]:
    """(shards with objects, shards with a manifest) among ``keys``."""
    written, committed = set(), set()
    for key in keys:
        rel = key.split(f"/{names.SHARDS_DIR}/", 1)[-1]
        if rel.endswith(names.MANIFEST_SUFFIX):
            committed.add(rel[: -len(names.MANIFEST_SUFFIX)])
        elif names.SHARD_SUFFIX + "/" in rel:
            written.add(rel.split(names.SHARD_SUFFIX + "/", 1)[0])
    return written, committed


def uncommitted(keys: Keys, t: float) -> bool:
    written, committed = shard_state(keys)
    return bool(written - committed)


def committed(n: int) -> Trigger:
    return lambda keys, t: len(shard_state(keys)[1]) >= n


MOMENTS: dict[str, Trigger] = {
    "shard half-written": uncommitted,
    "one shard committed": committed(1),
    "all committed, no index": lambda keys, t: committed(2)(keys, t) and not any(
        k.endswith(names.INDEX_FILE) for k in keys),
}


@pytest.fixture(scope="module")
def pair(recordings):
    """Two of the recordings: enough for a shard before and after each moment."""
    return recordings[:2]


@pytest.fixture(scope="module")
def pair_dataset(pair, tmp_path_factory):
    from paad_data.extraction.run import extract

    dataset = tmp_path_factory.mktemp("pair") / "ds"
    extract(pair, dataset, workers=1)
    return dataset


def orphans(fs, url: str) -> list[str]:
    """Objects under the dataset that no manifest lists, besides the top-level files."""
    root = url.removeprefix("s3://")
    store = RemoteDataset(url)
    listed = {f"{store.shard_key(s)}/{rel}" for s, m in store.manifests().items()
              for rel in m.files}
    listed |= {store.manifest_key(s) for s in store.manifests()}
    top = {f"{root}/{names.INDEX_FILE}", f"{root}/{names.DATASET_META_FILE}"}
    return sorted(k for k in fs.find(root) if k not in listed | top)


def run_and_kill(command: list[str], env: dict[str, str], fs, url: str, trigger: Trigger,
                 timeout_s: float = 90) -> bool:
    """Start ``command``; SIGKILL its process group when ``trigger`` fires. Killed?"""
    proc = subprocess.Popen(command, env=env, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    start = time.perf_counter()
    root = url.removeprefix("s3://")
    try:
        while proc.poll() is None and time.perf_counter() - start < timeout_s:
            try:
                keys = set(fs.find(root))
            except FileNotFoundError:
                keys = set()
            if trigger(keys, time.perf_counter() - start):
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
                return True
            time.sleep(0.005)
        return False
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


@pytest.mark.parametrize("moment", list(MOMENTS))
def test_a_killed_extraction_to_s3_is_completed_by_a_rerun(
    moment, cli, s3, s3fs_of, s3_server, pair, pair_dataset
) -> None:
    recs = upload(s3fs_of, pair, f"{s3}/recordings")
    url = f"{s3}/ds"
    env = {**os.environ, **s3_env(s3_server.endpoint)}
    command = [sys.executable, "-m", "paad_data", "extract", recs, "-o", url, "--workers", "1"]
    killed = run_and_kill(command, env, s3fs_of, url, MOMENTS[moment])
    assert killed, f"the run ended before the moment '{moment}'"
    # What the killed run left passes for no complete dataset.
    if not s3fs_of.exists(f"{url}/{names.INDEX_FILE}".removeprefix("s3://")):
        assert cli("validate", url).code != 0
        assert cli("split", url, "--by-day", "--test-count", "1").code != 0
    written, done = shard_state(set(s3fs_of.find(url.removeprefix("s3://"))))
    with Locations() as where:  # a reader sees committed shards only
        try:
            seen = {p.name[: -len(names.SHARD_SUFFIX)]
                    for p in (where.dataset(url, write=True) / names.SHARDS_DIR).iterdir()}
        except DatasetError:
            seen = set()
    assert seen <= done

    again = cli("extract", recs, "-o", url, "--workers", "1")
    assert again.code == 0, again.err
    assert orphans(s3fs_of, url) == []
    with Locations() as where:
        pulled = where.dataset(url)
        assert array_checksums(pulled) == array_checksums(pair_dataset)
        assert pq.read_table(pulled / names.INDEX_FILE).equals(
            pq.read_table(pair_dataset / names.INDEX_FILE))
    if moment == "shard half-written":
        assert written - done  # the kill did leave a half-written shard to clean up


def test_a_killed_forced_reextraction_leaves_no_complete_looking_dataset(
    cli, s3, s3fs_of, s3_server, pair
) -> None:
    recs = upload(s3fs_of, pair, f"{s3}/recordings")
    url = f"{s3}/ds"
    assert cli("extract", recs, "-o", url, "--workers", "1").code == 0
    env = {**os.environ, **s3_env(s3_server.endpoint)}
    command = [sys.executable, "-m", "paad_data", "extract", recs, "-o", url, "--workers", "1",
               "--force"]
    assert run_and_kill(command, env, s3fs_of, url, lambda keys, t: len(
        shard_state(keys)[1]) < len(pair))
    got = cli("validate", url)
    assert got.code == DatasetError.exit_code and "not committed" in got.error_line()
    assert cli("split", url, "--by-day", "--test-count", "1").code == DatasetError.exit_code
    assert cli("extract", recs, "-o", url, "--workers", "1").code == 0
    assert orphans(s3fs_of, url) == []
    assert cli("validate", url).code == 0
