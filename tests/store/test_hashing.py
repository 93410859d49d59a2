"""The recording hash: the sha256 of the bytes whether the background thread or the caller
hashed them, a folder's files with their names, and a read failure as a RecordingError."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import pytest

from paad_data.errors import RecordingError
from paad_data.store import hashing
from paad_data.store.hashing import RecordingHash, recording_sha256


@pytest.fixture
def blob(tmp_path: Path) -> Path:
    path = tmp_path / "r.bag"
    path.write_bytes(os.urandom(3 * 1024 * 1024 + 17))
    return path


@pytest.mark.parametrize("background", ["none", "handed over at once", "finished", "low"])
def test_the_digest_is_the_files_sha256(blob: Path, background: str,
                                        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(hashing, "BLOCK_BYTES", 1 << 16)  # many blocks
    hasher = RecordingHash(blob)
    if background != "none":
        hasher.start_background(low_priority=background == "low")
    if background in ("finished", "low"):
        assert hasher._thread is not None
        hasher._thread.join()
    assert hasher.hexdigest() == hashlib.sha256(blob.read_bytes()).hexdigest()


def test_a_folder_hashes_names_and_contents(tmp_path: Path) -> None:
    folder = tmp_path / "bag"
    (folder / "sub").mkdir(parents=True)
    (folder / "metadata.yaml").write_text("a")
    (folder / "sub" / "x.db3").write_bytes(b"bc")
    want = hashlib.sha256(b"metadata.yaml\0a" + b"sub/x.db3\0bc").hexdigest()
    assert recording_sha256(folder) == want
    (folder / "sub" / "x.db3").rename(folder / "sub" / "y.db3")
    assert recording_sha256(folder) != want


def test_a_file_that_goes_away_is_a_recording_error(tmp_path: Path) -> None:
    folder = tmp_path / "bag"
    folder.mkdir()
    (folder / "a.db3").write_bytes(b"1")
    (folder / "b.db3").write_bytes(b"2")
    hasher = RecordingHash(folder)
    (folder / "b.db3").unlink()
    with pytest.raises(RecordingError, match=r"b\.db3|bag: cannot read it to hash it"):
        hasher.hexdigest()
