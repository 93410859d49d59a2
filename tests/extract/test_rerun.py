"""Reruns, adding recordings, determinism across runs and worker counts, the CLI."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from bags import BagSpec, write_bag
from paad_data.cli.main import app
from typer.testing import CliRunner

from paad_data import names
from paad_data.config import ExtractConfig, config_to_toml
from paad_data.extraction.run import extract
from paad_data.store import layout
from paad_data.store.index import complete_shards


def tree_digest(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*")) if p.is_file()
    }


@pytest.fixture(scope="module")
def two_bags(tmp_path_factory):
    root = tmp_path_factory.mktemp("bags")
    a = write_bag(root / "a.bag", BagSpec(duration_s=8, manual=[(5.0, 6.0)]))
    b = write_bag(root / "b.bag", BagSpec(duration_s=7))
    return a, b


def test_second_recording_is_added_and_rerun_does_nothing(two_bags, tmp_path) -> None:
    a, b = two_bags
    ds = tmp_path / "ds"
    (ra,) = extract([a], ds)
    (rb,) = extract([b], ds)
    assert complete_shards(ds) == sorted([ra.shard, rb.shard])
    index = pq.read_table(layout.index_path(ds))
    assert index.num_rows == ra.n_samples + rb.n_samples
    assert sorted(set(index[names.COL_RECORDING].to_pylist())) == ["a.bag", "b.bag"]
    before = (layout.shard_path(ds, ra.shard) / "zarr.json").stat().st_mtime_ns
    (again,) = extract([a], ds)
    assert again.up_to_date
    assert (layout.shard_path(ds, ra.shard) / "zarr.json").stat().st_mtime_ns == before
    (forced,) = extract([a], ds, force=True)
    assert not forced.up_to_date
    assert forced.shard == ra.shard
    base = ExtractConfig()
    cfg = dataclasses.replace(base, output=dataclasses.replace(base.output, chunk_samples=8))
    (changed,) = extract([a], ds, cfg)
    assert not changed.up_to_date
    assert complete_shards(ds) == sorted([ra.shard, rb.shard])
    assert not any(p.name.startswith(names.TMP_PREFIX) for p in layout.shards_dir(ds).iterdir())
    assert json.loads((ds / names.DATASET_META_FILE).read_text())["format_version"] == 3


def test_same_bytes_whatever_the_run_or_worker_count(two_bags, tmp_path) -> None:
    a, b = two_bags
    extract([a, b], tmp_path / "one", workers=1)
    extract([a, b], tmp_path / "two", workers=2)
    one = tree_digest(tmp_path / "one")
    two = tree_digest(tmp_path / "two")
    assert one == two
    assert any(k.endswith("/image/c/0") for k in one)  # stored frames: one axis
    assert any(k.endswith("/path_image/c/0/0/0") for k in one)


def test_cli_extract_into_paad_toml_folder_and_inspect(two_bags, tmp_path, monkeypatch) -> None:
    a, _ = two_bags
    monkeypatch.chdir(tmp_path)
    (tmp_path / "paad.toml").write_text('[dataset]\ndir = "data/here"\n')
    runner = CliRunner()
    result = runner.invoke(app, ["extract", str(a)])
    assert result.exit_code == 0, result.output
    assert layout.index_path(tmp_path / "data" / "here").is_file()
    result = runner.invoke(app, ["inspect", "--json", str(a)])
    assert result.exit_code == 0, result.output
    (report,) = json.loads(result.stdout)
    index = pq.read_table(layout.index_path(tmp_path / "data" / "here"))
    assert report["extract"]["samples"] == index.num_rows
    assert report["disengagements"] == 1
    assert report["start_day"] == "2022-04-15"
    result = runner.invoke(app, ["extract", "--print-config"])
    assert result.stdout == config_to_toml(ExtractConfig())


def test_inspect_every_corpus_file_gives_a_summary_or_one_line(shared_dir) -> None:
    from paad_data.errors import PaadError
    from paad_data.extraction.inspect import inspect_recording
    from paad_data.recording import find_recordings

    paths = find_recordings([shared_dir / "corpus"])
    assert paths
    for path in paths:
        try:
            report = inspect_recording(path)
        except PaadError as err:
            message = str(err)
        else:
            message = ""
        if message:
            assert "\n" not in message
            continue
        assert report["topics"] or report["messages"] == 0
        assert "extract" in report
        if not report["extract"]["ok"]:
            assert report["extract"]["error"]
