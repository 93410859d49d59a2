"""Recordings on object storage: inspect reads a remote MCAP's summary or a ROS1 bag's
index with ranged requests; folders and prefixes are searched; http(s) URLs are read;
staging keeps to its size bound."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from s3_helpers import upload

from paad_data.recording.remote import find_remote
from paad_data.storage.errors import StorageError


@pytest.fixture(scope="module")
def mcap(tmp_path_factory) -> Path:
    from paad_data.synth import synthesize

    return synthesize(tmp_path_factory.mktemp("mcap"), days=1, recordings_per_day=1,
                      minutes=0.3, fmt="mcap", seed=2)[0]


def inspected(cli, target: str) -> dict:
    got = cli("inspect", target, "--json")
    assert got.code == 0, got.err
    return json.loads(got.out)[0]


@pytest.mark.parametrize("kind", ["mcap", "bag"])
def test_inspect_reads_only_the_index_of_a_remote_recording(
    kind, cli, s3, s3fs_of, mcap, recordings
) -> None:
    local = mcap if kind == "mcap" else recordings[0]
    url = f"{upload(s3fs_of, [local], f'{s3}/recs')}/{local.name}"
    remote, here = inspected(cli, url), inspected(cli, str(local))
    for key in ("format", "messages", "start_ns", "duration_s", "topics", "start_day"):
        assert remote[key] == here[key], key
    assert remote["path"] == url and remote["size"] == local.stat().st_size
    share = remote["bytes_read"] / remote["size"]
    # A 30-second recording has few chunks; the summary and index are still a small part.
    assert 0 < share < (0.2 if kind == "mcap" else 0.75), share
    assert remote["extract"]["ok"] is None and "--full" in remote["extract"]["error"]
    full = cli("inspect", url, "--json", "--full")
    assert json.loads(full.out)[0]["extract"]["samples"] == here["extract"]["samples"]


def test_prefixes_are_searched_like_folders(s3, s3fs_of, tmp_path, recordings) -> None:
    root = s3.removeprefix("s3://")
    s3fs_of.put_file(str(recordings[0]), f"{root}/field/a.bag")
    s3fs_of.pipe(f"{root}/field/a.bag.truth.json", b"{}")
    s3fs_of.pipe(f"{root}/field/ros2bag/metadata.yaml", b"x")
    s3fs_of.pipe(f"{root}/field/ros2bag/ros2bag_0.mcap", b"x")
    s3fs_of.pipe(f"{root}/field/sub/b.mcap", b"x")
    s3fs_of.pipe(f"{root}/field/notes.txt", b"x")
    assert find_remote(f"{s3}/field") == [f"{s3}/field/a.bag", f"{s3}/field/ros2bag",
                                          f"{s3}/field/sub/b.mcap"]


def test_http_urls_are_read_and_never_written(cli, s3, s3fs_of, s3_server, mcap) -> None:
    upload(s3fs_of, [mcap], f"{s3}/pub")
    url = s3fs_of.url(f"{s3.removeprefix('s3://')}/pub/{mcap.name}", expires=600)  # signed
    assert url.startswith(s3_server.endpoint) and "Signature" in url
    report = inspected(cli, url)
    assert report["messages"] > 0
    assert report["path"] == url.split("?", 1)[0]  # the signature is a secret: never shown
    got = cli("extract", url, "-o", f"{s3}/ds", "--workers", "1")
    assert got.code == 0, got.err
    refused = cli("validate", f"{s3_server.endpoint}/bucket/ds")
    assert refused.code == StorageError.exit_code and "read-only" in refused.error_line()


def test_staging_keeps_to_its_bound(cli, s3, s3fs_of, recordings, monkeypatch) -> None:
    url = f"{upload(s3fs_of, recordings[:1], f'{s3}/recs')}/{recordings[0].name}"
    monkeypatch.setenv("PAAD_STAGE_MAX_BYTES", "1000")
    got = cli("extract", url, "-o", f"{s3}/ds", "--workers", "1")
    assert got.code == StorageError.exit_code
    assert "PAAD_STAGE_MAX_BYTES" in got.error_line() and url in got.error_line()
    assert not s3fs_of.exists(f"{s3}/ds/index.parquet".removeprefix("s3://"))
