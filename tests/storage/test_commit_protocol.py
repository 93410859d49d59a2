"""The commit protocol on memory:// (no server): a shard counts once its manifest is
written; uncommitted objects are swept; a replaced shard leaves no stale object; a local
copy downloads only what changed and refuses bytes that differ from the manifest."""

from __future__ import annotations

import uuid
from pathlib import Path

import fsspec
import pytest

from paad_data import names
from paad_data.errors import DatasetError
from paad_data.storage.dataset import Manifest, RemoteDataset
from paad_data.storage.location import as_location, is_url, redact
from paad_data.storage.session import Locations


@pytest.fixture
def url() -> str:
    return f"memory://paad-{uuid.uuid4().hex[:8]}/ds"


def shard_folder(tmp_path: Path, n_chunks: int, tag: bytes = b"a") -> Path:
    folder = tmp_path / f"s{n_chunks}{tag.decode()}"
    for i in range(n_chunks):
        (folder / "label" / "c" / str(i)).mkdir(parents=True, exist_ok=True)
        (folder / "label" / "c" / str(i) / "0").write_bytes(tag * (i + 1))
    (folder / "label" / "zarr.json").write_text("{}")
    (folder / "zarr.json").write_text('{"node_type": "group", "attributes": {}}')
    return folder


def test_a_shard_counts_once_its_manifest_is_written(url, tmp_path) -> None:
    store = RemoteDataset(url)
    fs = fsspec.filesystem("memory")
    fs.pipe(f"{store.shard_key('half')}/label/c/0/0", b"x")  # a killed write
    assert store.manifests() == {} and store.uncommitted() == ["half"]
    manifest = store.push_shard(shard_folder(tmp_path, 2), "whole")
    assert set(store.manifests()) == {"whole"}
    assert manifest.files["label/c/1/0"][0] == 2
    assert store.sweep() == ["half"]
    assert not fs.exists(store.shard_key("half"))
    assert store.uncommitted() == []


def test_replacing_a_shard_removes_what_the_new_one_lacks(url, tmp_path) -> None:
    store = RemoteDataset(url)
    store.push_shard(shard_folder(tmp_path, 3), "s")
    store.push_shard(shard_folder(tmp_path, 1, b"b"), "s")
    fs = fsspec.filesystem("memory")
    keys = {k.split(".zarr/", 1)[1] for k in fs.find(store.shard_key("s"))}
    assert keys == {"zarr.json", "label/zarr.json", "label/c/0/0"}
    assert set(store.manifests()["s"].files) == keys


def test_a_local_copy_downloads_only_what_changed(url, tmp_path) -> None:
    store = RemoteDataset(url)
    store.push_shard(shard_folder(tmp_path, 2), "s")
    mirror = tmp_path / "mirror"
    store.pull(mirror)
    chunk = mirror / names.SHARDS_DIR / "s.zarr" / "label" / "c" / "1" / "0"
    assert chunk.read_bytes() == b"aa"
    stamp = chunk.stat().st_mtime_ns
    store.pull(mirror)
    assert chunk.stat().st_mtime_ns == stamp  # unchanged: not fetched again
    store.push_shard(shard_folder(tmp_path, 2, b"c"), "s")
    store.pull(mirror)
    assert chunk.read_bytes() == b"cc"
    store.delete_shard("s")
    store.pull(mirror)
    assert not (mirror / names.SHARDS_DIR / "s.zarr").exists()


def test_bytes_that_differ_from_the_manifest_are_refused(url, tmp_path) -> None:
    store = RemoteDataset(url)
    store.push_shard(shard_folder(tmp_path, 1), "s")
    fsspec.filesystem("memory").pipe(f"{store.shard_key('s')}/label/c/0/0", b"z")
    with pytest.raises(DatasetError, match="does not match its shard's manifest"):
        store.pull(tmp_path / "mirror")


def test_a_damaged_manifest_names_the_shard(url, tmp_path) -> None:
    store = RemoteDataset(url)
    fsspec.filesystem("memory").pipe(store.manifest_key("s"), b"{not json")
    with pytest.raises(DatasetError, match=r"s\.zarr\.manifest\.json: unreadable"):
        store.manifests()


def test_what_a_command_writes_is_committed_back(url, tmp_path) -> None:
    store = RemoteDataset(url)
    store.push_shard(shard_folder(tmp_path, 1), "s")
    fs = fsspec.filesystem("memory")
    with Locations() as where:
        local = where.dataset(url, write=True)
        (local / names.SPLITS_DIR / "x").mkdir(parents=True)
        (local / names.SPLITS_DIR / "x" / "train.parquet").write_bytes(b"p")
        (local / names.INDEX_FILE).write_bytes(b"i")
        where.commit()
    assert fs.cat(store.key(names.SPLITS_DIR, "x", "train.parquet")) == b"p"
    assert fs.cat(store.key(names.INDEX_FILE)) == b"i"
    assert set(store.manifests()) == {"s"}


def test_manifest_round_trip() -> None:
    m = Manifest("s", {"zarr.json": (3, "ab"), "a/c/0": (5, "cd")})
    assert Manifest.from_json(m.to_json(), "x") == m


@pytest.mark.parametrize(("given", "url"), [
    ("s3://b/p", True), ("gs://b/p", True), ("memory://x", True), ("https://h/x.bag", True),
    ("file:///tmp/x", False), ("/tmp/x", False), ("relative/x", False),
])
def test_locations(given, url) -> None:
    where = as_location(given)
    assert is_url(where) is url
    if not url:
        assert isinstance(where, Path)
    assert str(as_location("file:///tmp/a%20b")) == "/tmp/a b"


def test_redact_drops_user_password_and_query() -> None:
    assert redact("https://user:pw@host:9000/b/k.bag?X-Amz-Signature=s") == \
        "https://host:9000/b/k.bag"
