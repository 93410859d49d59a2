"""Fixtures: a local S3-protocol server (moto) on 127.0.0.1, with the environment that
points s3fs at it, a fresh bucket per test, and small synthetic recordings.

No test here talks to any other address: the endpoint is always the local server's (or a
closed port on 127.0.0.1), and AWS_* variables of the caller's environment are replaced.
"""

from __future__ import annotations

import sys
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import moto_server  # noqa: E402
from s3_helpers import s3_env  # noqa: E402

pytest.importorskip("s3fs", reason="s3fs is not installed (the cloud or dev extra)")


@pytest.fixture(scope="session")
def s3_server() -> Iterator[moto_server.S3Server]:
    try:
        server = moto_server.start()
    except RuntimeError as err:
        pytest.skip(f"no local S3 server: {err}")
    yield server
    server.stop()


@pytest.fixture
def s3(s3_server: moto_server.S3Server, monkeypatch: pytest.MonkeyPatch) -> Iterator[str]:
    """``s3://<fresh bucket>``, with this process's environment pointed at the server."""
    from paad_data.storage import fs as storage_fs

    for name, value in s3_env(s3_server.endpoint).items():
        monkeypatch.setenv(name, value)
    monkeypatch.delenv("AWS_PROFILE", raising=False)
    monkeypatch.delenv("AWS_SESSION_TOKEN", raising=False)
    storage_fs._cached.cache_clear()
    import s3fs

    s3fs.S3FileSystem.clear_instance_cache()
    bucket = f"b-{uuid.uuid4().hex[:12]}"
    fs = s3fs.S3FileSystem()
    fs.mkdir(bucket)
    yield f"s3://{bucket}"
    storage_fs._cached.cache_clear()
    s3fs.S3FileSystem.clear_instance_cache()


@pytest.fixture
def s3fs_of(s3: str):
    """An s3fs filesystem on the test server, for uploading inputs and listing objects."""
    import s3fs

    return s3fs.S3FileSystem(skip_instance_cache=True, use_listings_cache=False)


@pytest.fixture(scope="session")
def recordings(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """Six short ROS1 bags over two days (failures on both with seed 1)."""
    from paad_data.synth import synthesize

    out = tmp_path_factory.mktemp("recordings")
    return synthesize(out, days=2, recordings_per_day=3, minutes=0.2, fmt="bag", seed=1)


@pytest.fixture(scope="session")
def local_dataset(recordings: list[Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    from paad_data.extraction.run import extract

    dataset = tmp_path_factory.mktemp("local") / "ds"
    extract(recordings, dataset, workers=1)
    return dataset
