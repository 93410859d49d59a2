"""Helpers of the storage tests (a module of its own name: ``conftest`` is ambiguous
across test folders)."""

from __future__ import annotations

from pathlib import Path


def s3_env(endpoint: str) -> dict[str, str]:
    """The environment that points s3fs (and botocore) at the local server, and only it."""
    return {"AWS_ENDPOINT_URL": endpoint, "AWS_ACCESS_KEY_ID": "testing-key-id",
            "AWS_SECRET_ACCESS_KEY": "testing-secret-value", "AWS_DEFAULT_REGION": "us-east-1",
            "AWS_SHARED_CREDENTIALS_FILE": "/nonexistent", "AWS_CONFIG_FILE": "/nonexistent",
            "AWS_EC2_METADATA_DISABLED": "true"}


def upload(fs, files: list[Path], url: str) -> str:
    """Put ``files`` under ``url`` (``s3://bucket/prefix``); returns the prefix URL."""
    for file in files:
        fs.put_file(str(file), f"{url.removeprefix('s3://')}/{file.name}")
    return url
