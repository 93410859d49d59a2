"""The fsspec filesystem of a URL, opened with the storage options of ``paad.toml``, and
the back ends' errors turned into one-line ``StorageError``s that name the URL.

Credentials come from each cloud's own environment and config files (``AWS_*``,
``~/.aws``, ``GOOGLE_APPLICATION_CREDENTIALS``); an S3-compatible endpoint from
``AWS_ENDPOINT_URL`` or ``[storage.s3] endpoint_url`` in ``paad.toml``. paad.toml takes no
secrets (``storage.schema.json`` refuses them), so nothing secret is written anywhere.
"""

from __future__ import annotations

import contextlib
import errno
import functools
import json
import os
import re
import tomllib
from collections.abc import Iterator
from importlib import resources
from pathlib import Path
from typing import Any

from paad_data import names
from paad_data.errors import ConfigError, MissingExtraError
from paad_data.storage.errors import (
    StorageAuthError,
    StorageError,
    StorageNotFoundError,
    StorageUnreachableError,
)
from paad_data.storage.location import redact, scheme_of

# The package each scheme needs, and the extra that installs it.
PACKAGES = {"s3": "s3fs", "s3a": "s3fs", "gs": "gcsfs", "gcs": "gcsfs", "http": "aiohttp",
            "https": "aiohttp", "az": "adlfs", "abfs": "adlfs"}
# Names of environment variables whose values must never appear in a message.
_SECRET_ENV = ("AWS_SECRET_ACCESS_KEY", "AWS_SESSION_TOKEN", "AWS_ACCESS_KEY_ID",
               "GOOGLE_OAUTH_ACCESS_TOKEN", "AZURE_STORAGE_KEY")
_SECRET_KEY = re.compile(r"(?i)(secret|password|token|credential|^key$|access_key|session)")
_QUERY = re.compile(r"([a-z][a-z0-9+.-]*://[^\s'\"?]+)\?[^\s'\"]*")
_USERINFO = re.compile(r"(?i)\b([a-z][a-z0-9+.-]*://)[^\s/'\"@]+@")
_UNREACHABLE_ERRNOS = {errno.ECONNREFUSED, errno.EHOSTUNREACH, errno.ENETUNREACH,
                       errno.ETIMEDOUT, errno.ECONNRESET}


def project_options(scheme: str, cwd: Path | None = None) -> dict[str, Any]:
    """``[storage.<scheme>]`` of the ``paad.toml`` in ``cwd``, checked against its schema."""
    project = (Path.cwd() if cwd is None else cwd) / names.PROJECT_CONFIG_FILE
    if not project.is_file():
        return {}
    try:
        data = tomllib.loads(project.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{project}: not valid TOML: {err}") from None
    section = data.get("storage", {})
    if not section:
        return {}
    import jsonschema

    schema = json.loads(resources.files("paad_data.schemas").joinpath(
        "storage.schema.json").read_text(encoding="utf-8"))
    secret = _secret_key(section)
    if secret:
        raise ConfigError(f"{project}: [storage] {'.'.join(secret)}: no credentials here; "
                          "they belong in the cloud's own environment or config files")
    problems = sorted(jsonschema.Draft202012Validator(schema).iter_errors(section),
                      key=lambda e: list(map(str, e.path)))
    if problems:
        where = ".".join(str(p) for p in problems[0].path) or "(top level)"
        raise ConfigError(f"{project}: [storage] {where}: {scrub(problems[0].message)}")
    options: dict[str, Any] = dict(section.get(scheme, {}))
    return options


def _secret_key(table: object, where: tuple[str, ...] = ()) -> tuple[str, ...]:
    """The path of the first key that names a credential, at any depth (``s3.client_kwargs
    .aws_secret_access_key``); () where there is none."""
    if isinstance(table, dict):
        for key, value in table.items():
            path = (*where, str(key))
            if _SECRET_KEY.search(str(key)):
                return path
            found = _secret_key(value, path)
            if found:
                return found
    elif isinstance(table, list):
        for i, value in enumerate(table):
            found = _secret_key(value, (*where, str(i)))
            if found:
                return found
    return ()


def storage_options(url: str) -> dict[str, Any]:
    """What fsspec is given for ``url``: paad.toml's options, listings never cached (other
    processes write the same store)."""
    scheme = scheme_of(url)
    options = project_options(scheme)
    if scheme in ("s3", "s3a"):
        _check_endpoint_env()
        endpoint = options.pop("endpoint_url", None)
        if endpoint:
            options.setdefault("client_kwargs", {})["endpoint_url"] = endpoint
        options.setdefault("use_listings_cache", False)
        # botocore's standard retries (3 attempts, backoff): a dead endpoint is reported in
        # about a second instead of ten with the legacy default and s3fs's own loop.
        options.setdefault("config_kwargs", {"retries": {"max_attempts": 3, "mode": "standard"}})
    return options


# The environment variables botocore takes an S3 endpoint from.
ENDPOINT_ENV = ("AWS_ENDPOINT_URL_S3", "AWS_ENDPOINT_URL")
_ENDPOINT = re.compile(r"^https?://[^\s/@]+(/\S*)?$")


def _check_endpoint_env() -> None:
    """A ConfigError naming the variable where an endpoint variable is no http(s) URL
    (botocore would say only "Invalid endpoint")."""
    for name in ENDPOINT_ENV:
        value = os.environ.get(name, "").strip()
        if value and not _ENDPOINT.match(value):
            raise ConfigError(f"{name}={scrub(value)!r}: not an endpoint URL; write it with "
                              "its scheme, e.g. http://127.0.0.1:9000 or https://s3.example.org")


def _check_option_names(scheme: str, cls: type, given: dict[str, Any]) -> None:
    """A ConfigError naming paad.toml and the key where ``[storage.<scheme>]`` has a key
    that is no option of the scheme's filesystem (a typo would reach the back end's client
    as an unknown argument, and fail there at the first request)."""
    import inspect

    from fsspec.dircache import DirCache

    known = {"skip_instance_cache", "endpoint_url"}
    for klass in (*cls.__mro__, DirCache):
        init = vars(klass).get("__init__")
        if init is None:
            continue
        try:
            params = inspect.signature(init).parameters
        except (TypeError, ValueError):  # a builtin's __init__ without a signature
            continue
        known.update(name for name, p in params.items()
                     if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and name != "self")
    for key in given:
        if key not in known:
            import difflib

            close = difflib.get_close_matches(key, sorted(known), n=1)
            hint = f" (did you mean {close[0]}?)" if close else ""
            raise ConfigError(f"{Path.cwd() / names.PROJECT_CONFIG_FILE}: [storage.{scheme}] "
                              f"{key}: not an option of {cls.__module__}.{cls.__name__}{hint}")


def filesystem(url: str) -> tuple[Any, str]:
    """``(fs, path)`` for ``url``: the fsspec filesystem and the path within it."""
    with translate(url):
        return _filesystem(url)


@functools.lru_cache(maxsize=32)
def _cached(scheme: str, options: str) -> Any:
    import fsspec

    return fsspec.filesystem(scheme, **json.loads(options))


def _filesystem(url: str) -> tuple[Any, str]:
    scheme = scheme_of(url)
    try:
        import fsspec
    except ImportError as err:  # pragma: no cover - fsspec comes with the cloud extra
        raise MissingExtraError("fsspec", "cloud") from err
    options = json.dumps(storage_options(url), sort_keys=True)
    with _back_end(url, scheme):
        cls = fsspec.get_filesystem_class(scheme)
    _check_option_names(scheme, cls, project_options(scheme))
    with _back_end(url, scheme):
        fs = _cached(scheme, options)
    path = fs._strip_protocol(url)
    return fs, str(path).rstrip("/")


@contextlib.contextmanager
def _back_end(url: str, scheme: str) -> Iterator[None]:
    """fsspec's errors for a back end it cannot load or does not know, as one line."""
    try:
        yield
    except ImportError as err:
        raise MissingExtraError(PACKAGES.get(scheme, f"the fsspec back end for {scheme}://"),
                                "cloud") from err
    except ValueError as err:  # fsspec: "Protocol not known"
        raise StorageError(f"{redact(url)}: no storage back end for {scheme}:// ({err})"
                           ) from err


def scrub(text: str) -> str:
    """``text`` on one line, with every secret of the environment cut out."""
    return " ".join(redact_secrets(text).split())


def redact_secrets(text: str) -> str:
    """``text`` (its lines and spacing kept) without the environment's secrets, signed
    URLs' queries or URLs' user:password@."""
    for name in _SECRET_ENV:
        value = os.environ.get(name)
        if value and len(value) >= 4:
            text = text.replace(value, "***")
    text = _QUERY.sub(r"\1", text)  # signed URLs carry their signature in the query
    return _USERINFO.sub(r"\1", text)  # user:password@


def _reason(err: BaseException) -> str:
    text = str(err) or type(err).__name__
    return scrub(text)


def _is_unreachable(err: BaseException) -> bool:
    seen: set[int] = set()
    current: BaseException | None = err
    while current is not None and id(current) not in seen:
        seen.add(id(current))
        name = type(current).__name__
        if name in ("EndpointConnectionError", "ConnectTimeoutError", "ClientConnectorError",
                    "ServerTimeoutError", "ConnectionClosedError", "ProxyConnectionError",
                    "gaierror", "ClientConnectionError"):
            return True
        if isinstance(current, ConnectionError | TimeoutError):
            return True
        if isinstance(current, OSError) and current.errno in _UNREACHABLE_ERRNOS:
            return True
        current = current.__cause__ or current.__context__
    return False


def _status(err: BaseException) -> int:
    """The HTTP status of an http(s) back end's error (aiohttp's), else 0."""
    status = getattr(err, "status", 0)
    return status if isinstance(status, int) else 0


def _is_auth(err: BaseException) -> bool:
    name = type(err).__name__
    return isinstance(err, PermissionError) or _status(err) in (401, 403) or name in (
        "NoCredentialsError", "PartialCredentialsError", "RefreshWithMFAUnsupportedError",
        "DefaultCredentialsError", "RefreshError")


def classify(url: str, err: BaseException) -> StorageError:
    """The ``StorageError`` that says what went wrong with ``url``, in one line."""
    shown = redact(url)
    if isinstance(err, StorageError):
        return err
    if _is_auth(err):
        return StorageAuthError(
            f"{shown}: access denied ({_reason(err)}); check the credentials in the "
            "environment or the cloud's config files (AWS_PROFILE, AWS_ACCESS_KEY_ID, ...)")
    if _is_unreachable(err):
        return StorageUnreachableError(
            f"{shown}: the store does not answer ({_reason(err)}); check the endpoint "
            "(AWS_ENDPOINT_URL or [storage] in paad.toml) and the network")
    if isinstance(err, FileNotFoundError) or _status(err) == 404:
        reason = _reason(err)
        if "bucket" in reason.lower():
            return StorageNotFoundError(f"{shown}: {reason}; create it or fix the URL")
        return StorageNotFoundError(f"{shown}: no such object or prefix")
    return StorageError(f"{shown}: {type(err).__name__}: {_reason(err)}")


@contextlib.contextmanager
def translate(url: str) -> Iterator[None]:
    """Run a block of store access; a back end's error leaves it as a ``StorageError``."""
    try:
        yield
    except (StorageError, MissingExtraError, ConfigError):
        raise
    except Exception as err:
        raise classify(url, err) from None
