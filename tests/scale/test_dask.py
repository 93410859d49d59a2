"""Extraction on a Dask cluster gives the local executor's dataset, byte for byte, even
when a worker dies mid-run; failing recordings are reported while the others complete."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest

pytest.importorskip("distributed")

from distributed import Client, LocalCluster
from killer import KillOnce, temporary_shards

from paad_data import names
from paad_data.errors import IncompleteRunError, MissingExtraError
from paad_data.extraction.executors import TASK_PREFIX, ClusterStatus, DaskExecutor
from paad_data.extraction.pipeline import Progress
from paad_data.extraction.run import extract
from paad_data.store import layout
from paad_data.store.validate import array_checksums

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "extract"))
import bags


def assert_same_dataset(dataset: Path, reference: Path) -> None:
    assert array_checksums(dataset) == array_checksums(reference)
    index = pq.read_table(layout.index_path(dataset))
    assert index.equals(pq.read_table(layout.index_path(reference)))
    leftovers = [p for p in layout.shards_dir(dataset).iterdir()
                 if p.name.startswith(names.TMP_PREFIX)]
    assert not leftovers


@pytest.fixture(scope="module")
def cluster():
    """A running 2-worker cluster on loopback, as `--scheduler ADDRESS` would find one."""
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as running:
        yield running


def test_local_cluster_gives_the_local_dataset(recordings, local_dataset, tmp_path) -> None:
    statuses: list[ClusterStatus] = []
    events: list[Progress] = []
    dataset = tmp_path / "ds"
    results = extract(recordings, dataset, progress=events.append,
                      executor=DaskExecutor(workers=2, on_status=statuses.append))
    assert_same_dataset(dataset, local_dataset)
    assert [r.recording for r in results] == recordings
    rows = pq.read_table(layout.index_path(dataset)).num_rows
    assert statuses[-1] == ClusterStatus(total=6, done=6, failed=0, samples=rows, workers=2)
    assert [s.done for s in statuses] == list(range(7))
    assert {e.recording for e in events if e.done} == {p.name for p in recordings}


def test_a_worker_killed_mid_run_still_gives_the_local_dataset(
    recordings, local_dataset, cluster, tmp_path
) -> None:
    marker = tmp_path / "killed"
    dataset = tmp_path / "ds"
    with Client(cluster) as client:
        client.register_plugin(KillOnce(marker, layout.shards_dir(dataset)))
        try:
            statuses: list[ClusterStatus] = []
            extract(recordings, dataset,
                    executor=DaskExecutor(cluster.scheduler_address, on_status=statuses.append))
        finally:
            client.unregister_worker_plugin(KillOnce.name)
    key, n_files = marker.with_suffix(".fired").read_text().split()
    assert key.startswith(TASK_PREFIX)
    assert int(n_files) > 0  # the worker died with a shard half-written
    assert not temporary_shards(layout.shards_dir(dataset), key)
    assert_same_dataset(dataset, local_dataset)
    assert (statuses[-1].done, statuses[-1].failed) == (6, 0)


def test_a_recording_failing_twice_is_reported_and_the_rest_complete(
    recordings, cluster, tmp_path
) -> None:
    bad = bags.write_bag(tmp_path / "bad.bag", bags.BagSpec(duration_s=3, n_beams=320))
    good = recordings[:2]
    dataset = tmp_path / "ds"
    events: list[Progress] = []
    with pytest.raises(IncompleteRunError, match=r"1 of 3 recording\(s\) failed") as caught:
        extract([good[0], bad, good[1]], dataset, progress=events.append,
                executor=DaskExecutor(cluster.scheduler_address))
    err = caught.value
    assert err.exit_code == IncompleteRunError.exit_code
    assert [r.recording for r in err.completed] == good  # type: ignore[attr-defined]
    (failure,) = err.failed
    assert failure.recording == bad  # type: ignore[attr-defined]
    assert "EmptyRecordingError" in failure.error  # type: ignore[attr-defined]
    assert "wrong_beam_count" in failure.error  # type: ignore[attr-defined]
    # Each attempt reads the whole recording and reports it done before failing: two.
    assert sum(e.done for e in events if e.recording == "bad.bag") == 2
    index = pq.read_table(layout.index_path(dataset))
    assert set(index["recording"].to_pylist()) == {p.name for p in good}
    again = extract(good, dataset, executor=DaskExecutor(cluster.scheduler_address))
    assert all(r.up_to_date for r in again)


def test_cli_reports_each_failure_and_exits_incomplete(recordings, cluster, monkeypatch, capsys,
                                                       tmp_path) -> None:
    from paad_data.cli.main import run

    bad = bags.write_bag(tmp_path / "bad.bag", bags.BagSpec(duration_s=3, n_beams=320))
    monkeypatch.setattr(sys, "argv", ["paad-data", "extract", str(recordings[0]), str(bad),
                                      "-o", str(tmp_path / "ds"), "--executor", "dask",
                                      "--scheduler", cluster.scheduler_address])
    with pytest.raises(SystemExit) as caught:
        run()
    assert caught.value.code == IncompleteRunError.exit_code == 14
    out = capsys.readouterr()
    assert f"{recordings[0]}: extracted:" in out.out
    assert f"{bad}: failed: EmptyRecordingError" in out.err
    assert "paad-data: error:" in out.err and "1 of 2 recording(s) failed" in out.err


def test_dask_executor_without_the_extra_names_it(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed fails
    with pytest.raises(MissingExtraError, match=r"pip install 'paad-data\[dask\]'"):
        DaskExecutor(workers=2)


def test_cli_dask_without_the_extra_exits_with_its_code(recordings, monkeypatch, capsys,
                                                        tmp_path) -> None:
    from paad_data.cli.main import run

    monkeypatch.setitem(sys.modules, "distributed", None)
    monkeypatch.setattr(sys, "argv", ["paad-data", "extract", str(recordings[0]), "-o",
                                      str(tmp_path / "ds"), "--executor", "dask"])
    with pytest.raises(SystemExit) as caught:
        run()
    assert caught.value.code == MissingExtraError.exit_code
    assert "paad-data[dask]" in capsys.readouterr().err


@pytest.mark.parametrize(("args", "text"), [
    (["--executor", "spark"], "'spark' is not one of 'local', 'dask'"),
    (["--scheduler", "tcp://127.0.0.1:1"], "only with --executor dask"),
    (["--executor", "dask", "--scheduler", "tcp://127.0.0.1:1", "--workers", "2"],
     "drop --workers"),
])
def test_cli_rejects_inconsistent_options(args, text, recordings, monkeypatch, capsys,
                                          tmp_path) -> None:
    from paad_data.cli.main import run

    monkeypatch.setattr(sys, "argv", ["paad-data", "extract", str(recordings[0]), "-o",
                                      str(tmp_path / "ds"), *args])
    with pytest.raises(SystemExit) as caught:
        run()
    assert caught.value.code == 2
    assert text in capsys.readouterr().err
    assert not (tmp_path / "ds" / "index.parquet").exists()


def test_cli_extracts_on_a_running_cluster(recordings, local_dataset, cluster, monkeypatch,
                                           capsys, tmp_path) -> None:
    from paad_data.cli.main import run

    dataset = tmp_path / "ds"
    shutil.rmtree(dataset, ignore_errors=True)
    monkeypatch.setattr(sys, "argv", ["paad-data", "extract", *map(str, recordings), "-o",
                                      str(dataset), "--executor", "dask", "--scheduler",
                                      cluster.scheduler_address])
    run()
    out = capsys.readouterr()
    assert f"from {len(recordings)} recording(s)" in out.out
    assert "cluster: 6/6 recordings, 0 failed, 2 workers" in out.err
    assert_same_dataset(dataset, local_dataset)
