"""A dataset on object storage, and the commit protocol that makes a shard count there.

Object stores have no rename, so a shard is written in place under its final name and
counts only once its manifest (``shards/<name>.zarr.manifest.json``, every object of the
shard with its size and sha256) is written, last. ``sweep`` removes the objects of shards
without a manifest (a killed run's); the index and dataset.json go up after the shards.
Reading commands work on a local copy (``pull``): only committed shards, each file
checked against its manifest, and a persistent copy (``--cache DIR``) downloads only what
changed. docs/dataset-format.md, "On object storage", is the specification.
"""

from __future__ import annotations

import hashlib
import json
import logging
import shutil
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from paad_data import names
from paad_data.errors import DatasetError
from paad_data.storage.errors import StorageError
from paad_data.storage.fs import classify, filesystem, translate
from paad_data.storage.location import READ_ONLY_SCHEMES, redact, scheme_of

log = logging.getLogger(__name__)

# What the index and the skip check need of a shard: its metadata and two small arrays.
META_ARRAYS = (names.ARR_STAMP, names.ARR_LABEL)
_TOP_LAST = (names.DATASET_META_FILE, names.INDEX_FILE)  # uploaded in this order, last


@dataclass(frozen=True)
class Manifest:
    """A committed shard: ``files`` maps each object (relative to the shard) to its
    ``(size, sha256)``."""

    shard: str
    files: dict[str, tuple[int, str]]

    def to_json(self) -> bytes:
        data = {"format": names.MANIFEST_FORMAT, "shard": self.shard,
                "files": {k: {"size": s, "sha256": h} for k, (s, h) in sorted(self.files.items())}}
        return (json.dumps(data, indent=1, sort_keys=True) + "\n").encode()

    @classmethod
    def from_json(cls, data: bytes, where: str) -> Manifest:
        try:
            raw = json.loads(data)
            files = {str(k): (int(v["size"]), str(v["sha256"])) for k, v in raw["files"].items()}
            return cls(str(raw["shard"]), files)
        except (ValueError, KeyError, TypeError, AttributeError) as err:
            raise DatasetError(f"{where}: unreadable shard manifest ({err}); extract the "
                               "recording again with --force") from err


def file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as src:
        while block := src.read(1 << 22):
            digest.update(block)
    return digest.hexdigest()


def _upload_order(rel: str) -> tuple[int, str]:
    """Chunk files first, then the arrays' zarr.json, the group's zarr.json last."""
    if rel == "zarr.json":
        return (2, rel)
    return (1, rel) if rel.endswith("/zarr.json") else (0, rel)


class RemoteDataset:
    """The dataset at ``url`` (``s3://bucket/prefix``, ``gs://...``, ``memory://...``)."""

    def __init__(self, url: str) -> None:
        if scheme_of(url) in READ_ONLY_SCHEMES:
            raise StorageError(f"{redact(url)}: {scheme_of(url)}:// is read-only here; a "
                               "dataset needs a store that takes writes (s3://, gs://, ...)")
        self.url = url.rstrip("/")
        self.fs, self.root = filesystem(self.url)

    # -- keys ---------------------------------------------------------------------------
    def key(self, *parts: str) -> str:
        return "/".join([self.root, *parts])

    def shard_key(self, shard: str) -> str:
        return self.key(names.SHARDS_DIR, f"{shard}{names.SHARD_SUFFIX}")

    def manifest_key(self, shard: str) -> str:
        return self.key(names.SHARDS_DIR, f"{shard}{names.MANIFEST_SUFFIX}")

    def _translate(self) -> Any:
        return translate(self.url)

    # -- reading ------------------------------------------------------------------------
    def check_reachable(self) -> None:
        """Raise the StorageError of the store (no credentials, no bucket, no endpoint):
        listing the bucket is the one request every back end answers with its reason."""
        if scheme_of(self.url) == "memory":
            return
        check_bucket(self.url, self.fs, self.root)

    def exists(self, rel: str) -> bool:
        with self._translate():
            return bool(self.fs.exists(self.key(rel)))

    def _entries(self) -> list[str]:
        folder = self.key(names.SHARDS_DIR)
        with self._translate():
            if not self.fs.exists(folder):
                return []
            return sorted(str(p).rstrip("/").rsplit("/", 1)[-1]
                          for p in self.fs.ls(folder, detail=False))

    def manifests(self) -> dict[str, Manifest]:
        """Every committed shard's manifest, by shard name."""
        found = [e[: -len(names.MANIFEST_SUFFIX)] for e in self._entries()
                 if e.endswith(names.MANIFEST_SUFFIX)]
        if not found:
            return {}
        keys = [self.manifest_key(s) for s in found]
        with self._translate():
            blobs = self.fs.cat(keys)
        return {s: Manifest.from_json(blobs[k], f"{redact(self.url)}/{names.SHARDS_DIR}/"
                                      f"{s}{names.MANIFEST_SUFFIX}")
                for s, k in zip(found, keys, strict=True)}

    def uncommitted(self) -> list[str]:
        """Shards with objects but no manifest: a running or a killed write."""
        entries = set(self._entries())
        return sorted(e[: -len(names.SHARD_SUFFIX)] for e in entries
                      if e.endswith(names.SHARD_SUFFIX)
                      and f"{e[: -len(names.SHARD_SUFFIX)]}{names.MANIFEST_SUFFIX}"
                      not in entries)

    # -- writing ------------------------------------------------------------------------
    def delete_shard(self, shard: str) -> None:
        """Uncommit the shard (manifest first), then remove its objects."""
        with self._translate():
            if self.fs.exists(self.manifest_key(shard)):
                self.fs.rm(self.manifest_key(shard))
            if self.fs.exists(self.shard_key(shard)):
                self.fs.rm(self.shard_key(shard), recursive=True)

    def sweep(self, keep: Iterable[str] = ()) -> list[str]:
        """Remove the objects of every uncommitted shard but ``keep``; returns their names."""
        kept = set(keep)
        gone = [s for s in self.uncommitted() if s not in kept]
        for shard in gone:
            log.info("%s: removing shard %s, left uncommitted by an interrupted run",
                     redact(self.url), shard)
            with self._translate():
                self.fs.rm(self.shard_key(shard), recursive=True)
        return gone

    def push_shard(self, folder: Path, shard: str) -> Manifest:
        """Write the complete local shard ``folder`` as ``shard`` and commit it.

        An older shard of that name is uncommitted first (its manifest removed), so no
        reader takes a mix; objects of it that the new one lacks are removed before the
        new manifest is written."""
        files = sorted((p.relative_to(folder).as_posix() for p in folder.rglob("*")
                        if p.is_file()), key=_upload_order)
        manifest = Manifest(shard, {rel: ((folder / rel).stat().st_size,
                                          file_sha256(folder / rel)) for rel in files})
        base = self.shard_key(shard)
        with self._translate():
            if self.fs.exists(self.manifest_key(shard)):
                self.fs.rm(self.manifest_key(shard))
            for group in (0, 1, 2):
                batch = [rel for rel in files if _upload_order(rel)[0] == group]
                if batch:
                    self.fs.put([str(folder / rel) for rel in batch],
                                [f"{base}/{rel}" for rel in batch])
            stale = [str(k) for k in (self.fs.find(base) if self.fs.exists(base) else [])
                     if str(k)[len(base) + 1:] not in manifest.files]
            if stale:
                self.fs.rm(stale)
            self.fs.pipe(self.manifest_key(shard), manifest.to_json())
        return manifest

    def put_files(self, mirror: Path, rels: Sequence[str]) -> None:
        """Upload these files of ``mirror`` (dataset.json and the index after the others)."""
        ordered = sorted(rels, key=lambda r: (_TOP_LAST.index(r) + 1 if r in _TOP_LAST else 0, r))
        with self._translate():
            for rel in ordered:
                self.fs.put_file(str(mirror / rel), self.key(rel))

    def delete_files(self, rels: Sequence[str]) -> None:
        with self._translate():
            for rel in rels:
                if self.fs.exists(self.key(rel)):
                    self.fs.rm(self.key(rel))

    # -- the local copy -----------------------------------------------------------------
    def pull(self, mirror: Path, *, arrays: Sequence[str] | None = None) -> dict[str, Manifest]:
        """Make ``mirror`` a copy of the committed dataset (only the ``arrays`` named of
        each shard, plus every zarr.json, where given); returns the manifests.

        Files already in ``mirror`` whose manifest entry is unchanged are kept; shards no
        longer committed are removed, so ``mirror`` never holds more than the store."""
        self.check_reachable()
        manifests = self.manifests()
        state = mirror / names.MIRROR_STATE_DIR
        state.mkdir(parents=True, exist_ok=True)
        shards = mirror / names.SHARDS_DIR
        shards.mkdir(parents=True, exist_ok=True)
        for entry in list(shards.iterdir()):
            shard = entry.name[: -len(names.SHARD_SUFFIX)]
            if shard not in manifests:
                shutil.rmtree(entry, ignore_errors=True)
                (state / f"{shard}.json").unlink(missing_ok=True)
        remote: list[str] = []
        local: list[Path] = []
        expect: list[tuple[Path, int, str, str]] = []
        for shard, manifest in sorted(manifests.items()):
            had = state / f"{shard}.json"
            known = Manifest.from_json(had.read_bytes(), str(had)).files if had.is_file() else {}
            base = shards / f"{shard}{names.SHARD_SUFFIX}"
            for rel, (size, sha) in sorted(manifest.files.items()):
                top = rel.split("/", 1)[0]
                if arrays is not None and rel != "zarr.json" and top not in arrays \
                        and not rel.endswith("/zarr.json"):
                    continue
                target = base / rel
                if known.get(rel) == (size, sha) and target.is_file() \
                        and target.stat().st_size == size:
                    continue
                target.parent.mkdir(parents=True, exist_ok=True)
                remote.append(f"{self.shard_key(shard)}/{rel}")
                local.append(target)
                expect.append((target, size, sha, f"{shard}{names.SHARD_SUFFIX}/{rel}"))
        self._download(remote, local, [rel for _, _, _, rel in expect])
        for target, size, sha, rel in expect:
            if target.stat().st_size != size or file_sha256(target) != sha:
                target.unlink(missing_ok=True)
                raise DatasetError(f"{redact(self.url)}/{names.SHARDS_DIR}/{rel}: does not "
                                   "match its shard's manifest (written while read?); rerun")
        for shard, manifest in manifests.items():
            (state / f"{shard}.json").write_bytes(manifest.to_json())
        self._pull_top(mirror)
        return manifests

    def _download(self, remote: list[str], local: list[Path], rels: list[str]) -> None:
        """Get the objects ``remote`` (``rels`` under shards/) into ``local``; an object
        that is not there (a manifest lists it, the store lacks it) is a DatasetError
        naming it."""
        if not remote:
            return
        gone: list[str] = []
        with self._translate():
            try:
                self.fs.get(remote, [str(p) for p in local])
            except FileNotFoundError:
                gone = [rel for key, rel in zip(remote, rels, strict=True)
                        if not self.fs.exists(key)]
                if not gone:
                    raise
        if gone:
            more = f" (and {len(gone) - 1} more)" if len(gone) > 1 else ""
            raise DatasetError(f"{redact(self.url)}/{names.SHARDS_DIR}/{gone[0]}{more}: in its "
                               "shard's manifest but not in the store (a chunk deleted?); "
                               "rerun `paad-data extract --force` for this recording")

    def _pull_top(self, mirror: Path) -> None:
        """dataset.json, the index and the split files, as the store has them."""
        with self._translate():
            for rel in _TOP_LAST:
                target = mirror / rel
                if self.fs.exists(self.key(rel)):
                    self.fs.get_file(self.key(rel), str(target))
                else:
                    target.unlink(missing_ok=True)
            splits = self.key(names.SPLITS_DIR)
            local_splits = mirror / names.SPLITS_DIR
            shutil.rmtree(local_splits, ignore_errors=True)
            if self.fs.exists(splits):
                for key in self.fs.find(splits):
                    rel = str(key)[len(self.root) + 1:]
                    (mirror / rel).parent.mkdir(parents=True, exist_ok=True)
                    self.fs.get_file(str(key), str(mirror / rel))


def check_bucket(url: str, fs: Any, root: str) -> None:
    """List the bucket of ``root``: a StorageError for bad credentials, a missing bucket or
    an endpoint that does not answer (``exists`` would say False to all three)."""
    bucket = root.strip("/").split("/", 1)[0]
    try:
        fs.ls(bucket, detail=False)
    except FileNotFoundError as err:
        raise classify(url, FileNotFoundError(f"bucket {bucket} does not exist")) from err
    except Exception as err:
        raise classify(url, err) from err
