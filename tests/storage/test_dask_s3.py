"""A 2-worker Dask LocalCluster extracting six recordings from s3:// to s3:// writes the
local executor's dataset, also when a worker is killed while it writes a shard."""

from __future__ import annotations

import pyarrow.parquet as pq
import pytest
from s3_helpers import upload

pytest.importorskip("distributed")

from dask_killer import KillWhileWriting
from distributed import Client, LocalCluster

from paad_data import names
from paad_data.extraction.executors import TASK_PREFIX, ClusterStatus, DaskExecutor
from paad_data.extraction.run import extract
from paad_data.storage.session import Locations
from paad_data.store.validate import array_checksums


def same_as_local(url: str, local) -> None:
    with Locations() as where:
        pulled = where.dataset(url)
        assert array_checksums(pulled) == array_checksums(local)
        assert pq.read_table(pulled / names.INDEX_FILE).equals(
            pq.read_table(local / names.INDEX_FILE))


def test_dask_s3_to_s3_gives_the_local_dataset(
    s3, s3fs_of, recordings, local_dataset, tmp_path, monkeypatch
) -> None:
    assert len(recordings) == 6
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    monkeypatch.setenv("TMPDIR", str(scratch))  # the workers' scratch folders go here
    recs = upload(s3fs_of, recordings, f"{s3}/recordings")
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        statuses: list[ClusterStatus] = []
        results = extract([recs], f"{s3}/ds", executor=DaskExecutor(
            cluster.scheduler_address, on_status=statuses.append))
        assert [r.recording for r in results] == [f"{recs}/{p.name}" for p in recordings]
        assert (statuses[-1].done, statuses[-1].failed, statuses[-1].workers) == (6, 0, 2)
        same_as_local(f"{s3}/ds", local_dataset)

        marker = tmp_path / "killed"
        with Client(cluster) as client:
            client.register_plugin(KillWhileWriting(marker, scratch))
            try:
                statuses = []
                extract([recs], f"{s3}/killed", executor=DaskExecutor(
                    cluster.scheduler_address, on_status=statuses.append))
            finally:
                client.unregister_worker_plugin(KillWhileWriting.name)
    fired = marker.with_suffix(".fired")
    assert fired.is_file(), "the worker was not killed mid-shard"
    key, n_chunks = fired.read_text().split()
    assert key.startswith(TASK_PREFIX) and int(n_chunks) > 0
    assert (statuses[-1].done, statuses[-1].failed) == (6, 0)
    same_as_local(f"{s3}/killed", local_dataset)
