"""Bad credentials, a missing bucket and an unreachable endpoint each end a command with
one line naming the URL (never a secret) and an exit code of their own."""

from __future__ import annotations

import moto_server
import pytest
from s3_helpers import s3_env

from paad_data.storage.errors import (
    StorageAuthError,
    StorageNotFoundError,
    StorageUnreachableError,
)

SECRET = "testing-secret-value"


@pytest.fixture(scope="module")
def auth_server():
    """A second server that checks signatures against its (empty) user list: every
    access key is unknown to it, as a revoked or mistyped one is to S3."""
    try:
        server = moto_server.start({"INITIAL_NO_AUTH_ACTION_COUNT": "0"})
    except RuntimeError as err:
        pytest.skip(f"no local S3 server: {err}")
    yield server
    server.stop()


def use(monkeypatch, endpoint: str) -> None:
    from paad_data.storage import fs as storage_fs

    for name, value in s3_env(endpoint).items():
        monkeypatch.setenv(name, value)
    storage_fs._cached.cache_clear()
    import s3fs

    s3fs.S3FileSystem.clear_instance_cache()


def commands(url: str, recording: str) -> list[tuple[str, ...]]:
    return [("extract", recording, "-o", f"{url}/ds"), ("validate", f"{url}/ds"),
            ("inspect", f"{url}/recordings/x.mcap")]


def check(got, url: str, code: int) -> None:
    line = got.error_line()
    assert got.code == code, got.err
    assert url in line
    assert SECRET not in got.err and "testing-key-id" not in got.err


def test_bad_credentials(cli, auth_server, monkeypatch, recordings) -> None:
    use(monkeypatch, auth_server.endpoint)
    for args in commands("s3://some-bucket", str(recordings[0])):
        check(cli(*args), "s3://some-bucket", StorageAuthError.exit_code)


def test_missing_bucket(cli, s3, monkeypatch, recordings) -> None:
    url = "s3://no-such-bucket-here"
    for args in commands(url, str(recordings[0])):
        got = cli(*args)
        check(got, url, StorageNotFoundError.exit_code)
        assert "no-such-bucket-here" in got.error_line()


def test_unreachable_endpoint(cli, monkeypatch, recordings) -> None:
    use(monkeypatch, f"http://127.0.0.1:{moto_server.free_port()}")  # nothing listens there
    for args in commands("s3://some-bucket", str(recordings[0]))[:2]:
        check(cli(*args), "s3://some-bucket", StorageUnreachableError.exit_code)


def test_exit_codes_are_distinct() -> None:
    from paad_data import errors

    codes = [c.exit_code for c in vars(errors).values()
             if isinstance(c, type) and issubclass(c, errors.PaadError)]
    ours = [StorageAuthError.exit_code, StorageNotFoundError.exit_code,
            StorageUnreachableError.exit_code]
    assert len(set(ours)) == 3 and not set(ours) & set(codes)


def test_secrets_in_paad_toml_are_refused(cli, tmp_path, monkeypatch) -> None:
    (tmp_path / "paad.toml").write_text('[storage.s3]\nsecret = "abc"\n')
    monkeypatch.chdir(tmp_path)
    got = cli("validate", "s3://bucket/ds")
    assert got.code == 3 and "credentials" in got.error_line() and "abc" not in got.err


def test_a_missing_back_end_names_its_package_and_extra(cli, monkeypatch) -> None:
    import importlib

    from paad_data.storage import fs as storage_fs

    registry = importlib.import_module("fsspec.registry")  # the module, not fsspec.registry

    fake = {"class": "paad_no_such_module.FileSystem", "err": "Install it"}
    monkeypatch.setitem(registry.known_implementations, "gs", fake)
    monkeypatch.delitem(registry._registry, "gs", raising=False)
    storage_fs._cached.cache_clear()
    got = cli("validate", "gs://bucket/ds")
    assert got.code == 13
    assert got.error_line() == ("paad-data: error: gcsfs is not installed: install it with "
                                "`pip install 'paad-data[cloud]'`")
