"""Errors of object storage: each names the URL (never a credential) and has its own exit
code, so a script can tell bad credentials from a missing bucket from a dead endpoint."""

from __future__ import annotations

from paad_data.errors import PaadError


class StorageError(PaadError):
    """A URL that cannot be read or written for another reason than the three below."""

    exit_code = 20


class StorageAuthError(StorageError, PermissionError):
    """The store refused the credentials (missing, wrong or without the right)."""

    exit_code = 21


class StorageNotFoundError(StorageError, FileNotFoundError):
    """The bucket, or the object or prefix named, does not exist."""

    exit_code = 22


class StorageUnreachableError(StorageError, ConnectionError):
    """No answer from the store's endpoint (address, port, network)."""

    exit_code = 23
