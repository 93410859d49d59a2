"""Local paths for the URLs a command is given: datasets, split files and run folders are
pulled into a local copy before the command runs, and what it wrote is pushed back after.

``Locations`` is the one resolver commands use::

    with Locations() as where:
        dataset = where.dataset(location, write=True)   # a Path, pulled if a URL
        ...                                             # the command, on local paths
        where.commit()  # changed shards committed, other files uploaded, the index last
    # on exit: output folders uploaded, scratch copies removed

A local location is returned as it is and nothing is copied.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import logging
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from paad_data import names
from paad_data.errors import DatasetError, PaadError
from paad_data.storage.dataset import RemoteDataset
from paad_data.storage.errors import StorageError
from paad_data.storage.fs import filesystem, translate
from paad_data.storage.location import (
    READ_ONLY_SCHEMES,
    as_location,
    basename,
    is_url,
    join,
    redact,
    scheme_of,
)

log = logging.getLogger(__name__)


def _snapshot(folder: Path) -> dict[str, tuple[int, int]]:
    """Every file under ``folder`` (the mirror's own state left out): size, mtime."""
    out = {}
    for path in folder.rglob("*"):
        rel = path.relative_to(folder).as_posix()
        if path.is_file() and not rel.startswith(names.MIRROR_STATE_DIR):
            stat = path.stat()
            out[rel] = (stat.st_size, stat.st_mtime_ns)
    return out


@dataclass
class _Pulled:
    url: str
    local: Path
    store: RemoteDataset | None = None
    before: dict[str, tuple[int, int]] = field(default_factory=dict)
    write: bool = False


class Locations(contextlib.ExitStack):
    """Hands out local paths for locations; pushes written ones back on a clean exit."""

    def __init__(self, scratch: Path | None = None) -> None:
        super().__init__()
        self._scratch = scratch
        self._pulled: list[_Pulled] = []
        self._names: list[tuple[Path, str]] = []  # local copy, the URL it stands for

    def _name(self, local: Path, url: str) -> None:
        self._names.append((local, url))

    def __exit__(self, *exc: object) -> bool:
        error = exc[1] if len(exc) > 1 else None
        if isinstance(error, PaadError) and len(error.args) == 1 and \
                isinstance(error.args[0], str):
            # An error raised on a local copy names the URL it stands for (the copy goes).
            error.args = (self.shown_text(error.args[0]),)
        return bool(super().__exit__(*exc))  # type: ignore[arg-type]

    def shown(self, location: object) -> str:
        """How messages name ``location``: a local copy (or a file in one) as the URL it
        stands for, without user, password or query; anything else as it is."""
        if isinstance(location, str):
            return redact(location) if is_url(location) else location
        path = Path(str(location))
        for local, url in sorted(self._names, key=lambda n: -len(str(n[0]))):
            for form in (local, local.resolve()):
                if path == form:
                    return redact(url)
                if path.is_relative_to(form):
                    return join(redact(url), path.relative_to(form).as_posix())
        return str(location)

    def shown_text(self, text: str) -> str:
        """``text`` with every local copy's path replaced by the URL it stands for."""
        for local, url in sorted(self._names, key=lambda n: -len(str(n[0]))):
            for form in {str(local.resolve()), str(local)}:
                text = text.replace(form, redact(url))
        return text

    def _tmp(self, name: str) -> Path:
        if self._scratch is None:
            self._scratch = Path(self.enter_context(
                tempfile.TemporaryDirectory(prefix="paad-remote-")))
        folder = self._scratch / hashlib.sha1(name.encode()).hexdigest()[:12]  # noqa: S324
        folder.mkdir(parents=True, exist_ok=True)
        return folder

    def _within(self, url: str) -> Path | None:
        """The local path of ``url`` where it lies inside an already pulled location."""
        for pulled in self._pulled:
            base = pulled.url.rstrip("/")
            if url.rstrip("/") == base:
                return pulled.local
            if url.startswith(base + "/"):
                return pulled.local / url[len(base) + 1:]
        return None

    def dataset(self, location: str | Path, *, write: bool = False,
                cache: Path | None = None, arrays: tuple[str, ...] | None = None) -> Path:
        """A local copy of the dataset at ``location`` (committed shards only); with
        ``write`` what the command changes in it is committed back on exit. ``cache``:
        keep the copy there (per URL) and download only what changed next time."""
        where = as_location(location)
        if not is_url(where):
            return Path(where)
        url = str(where)
        store = RemoteDataset(url)
        if cache is not None:
            local = cache / hashlib.sha1(url.encode()).hexdigest()[:12] / basename(url)  # noqa: S324
        else:
            local = self._tmp(url) / (basename(url) or "dataset")
        local.mkdir(parents=True, exist_ok=True)
        manifests = store.pull(local, arrays=arrays)
        if not manifests and not (local / names.DATASET_META_FILE).is_file() and not write:
            raise DatasetError(f"{redact(url)}: no dataset here; run `paad-data extract "
                               f"RECORDING -o {redact(url)}`")
        self._name(local, url)
        _require_committed(url, local, set(manifests))
        self._pulled.append(_Pulled(url, local, store, _snapshot(local), write))
        return local

    def input(self, location: str | Path) -> Path:
        """A local copy of a file or folder (a split file, a run folder, a checkpoint's
        folder); a URL inside a dataset already pulled maps into its copy."""
        where = as_location(location)
        if not is_url(where):
            return Path(where)
        url = str(where)
        inside = self._within(url)
        if inside is not None:
            return inside
        fs, path = filesystem(url)
        local = self._tmp(url) / (basename(url) or "input")
        with translate(url):
            if fs.isdir(path):
                fs.get(path, str(local), recursive=True)
            else:
                fs.get_file(path, str(local))
        self._pulled.append(_Pulled(url, local))
        self._name(local, url)
        return local

    def output(self, location: str | Path, *, pull: bool = False) -> Path:
        """A local folder for output to ``location``, uploaded on exit (also after a
        failure: a partial run folder is kept, as on a local disk); ``pull``: start from
        what is there (``--resume``)."""
        where = as_location(location)
        if not is_url(where):
            return Path(where)
        url = str(where)
        local = self._tmp(url) / (basename(url) or "output")
        fs, path = filesystem(url)
        with translate(url):
            if pull and fs.exists(path):
                fs.get(path, str(local), recursive=True)
        local.mkdir(parents=True, exist_ok=True)
        self.callback(self._upload, local, url)
        self._name(local, url)
        return local

    def output_file(self, location: str | Path) -> Path:
        """A local path for a file to write to ``location``, uploaded on a clean exit (a
        picture, an annotated MCAP)."""
        where = as_location(location)
        if not is_url(where):
            return Path(where)
        url = str(where)
        if scheme_of(url) in READ_ONLY_SCHEMES:
            raise StorageError(f"{redact(url)}: {scheme_of(url)}:// is read-only here; write "
                               "to a store that takes writes (s3://, gs://, ...) or a path")
        filesystem(url)  # a missing back end or bad settings stop the command before it works
        local = self._tmp(url) / (basename(url) or "output")
        self.push(functools.partial(self._upload_file, local, url))
        self._name(local, url)
        return local

    @staticmethod
    def _upload_file(local: Path, url: str, *exc: object) -> bool:
        if exc and exc[0] is not None:
            return False  # the command failed: nothing to upload
        if local.is_file():
            fs, path = filesystem(url)
            with translate(url):
                fs.put_file(str(local), path)
            log.info("%s: uploaded", redact(url))
        return False

    @staticmethod
    def _upload(local: Path, url: str) -> None:
        if not local.exists():
            return
        fs, path = filesystem(url)
        files = sorted(p for p in local.rglob("*") if p.is_file())
        with translate(url):
            for file in files:
                fs.put_file(str(file), f"{path}/{file.relative_to(local).as_posix()}")
        log.info("%s: uploaded %d file(s)", redact(url), len(files))

    def recording(self, location: str | Path) -> Path:
        """A local recording: a URL is staged into the scratch folder (size-bounded)."""
        from paad_data.recording.remote import stage

        where = as_location(location)
        if not is_url(where):
            return Path(where)
        local = stage(str(where), self._tmp(str(where)))[0]
        self._name(local, str(where))
        return local

    def commit(self) -> None:
        """Push what the command changed in the datasets opened with ``write``."""
        for pulled in self._pulled:
            if pulled.write and pulled.store is not None:
                commit(pulled.store, pulled.local, pulled.before)
                pulled.before = _snapshot(pulled.local)


def _require_committed(url: str, local: Path, committed: set[str]) -> None:
    """DatasetError where the index names a shard without a manifest: a run that was
    replacing it was killed, and no reader may take the dataset for complete."""
    index = local / names.INDEX_FILE
    if not index.is_file():
        return
    import pyarrow.parquet as pq

    named = set(pq.read_table(index, columns=[names.COL_SHARD]).column(0).to_pylist())
    missing = sorted(named - committed)
    if missing:
        raise DatasetError(f"{redact(url)}: the index names {len(missing)} shard(s) not "
                           f"committed ({missing[0]}, ...): an extraction was interrupted; "
                           "rerun `paad-data extract`")


def commit(store: RemoteDataset, mirror: Path, before: dict[str, tuple[int, int]]) -> None:
    """Push what changed in ``mirror`` since ``before``: each changed shard committed,
    removed shards deleted, other files uploaded, dataset.json and the index last."""
    after = _snapshot(mirror)
    changed = {rel for rel, stat in after.items() if before.get(rel) != stat}
    removed = set(before) - set(after)
    prefix = f"{names.SHARDS_DIR}/"

    def shard_of(rel: str) -> str:
        return rel[len(prefix):].split("/", 1)[0][: -len(names.SHARD_SUFFIX)]

    touched = {shard_of(r) for r in changed | removed if r.startswith(prefix)}
    for shard in sorted(touched):
        if shard.startswith(names.TMP_PREFIX):
            continue
        folder = mirror / names.SHARDS_DIR / f"{shard}{names.SHARD_SUFFIX}"
        if (folder / "zarr.json").is_file():
            store.push_shard(folder, shard)
        elif not folder.exists():
            store.delete_shard(shard)
    others = sorted(r for r in changed if not r.startswith(prefix))
    store.delete_files(sorted(r for r in removed if not r.startswith(prefix)))
    store.put_files(mirror, others)


def clear(folder: Path) -> None:
    shutil.rmtree(folder, ignore_errors=True)
