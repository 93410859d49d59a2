"""A shard opened to read: its arrays read whole chunks, and a chunk that is missing or does
not decode is a ``ChunkError`` naming the shard, array, chunk and rows.

Zarr v3 reads a missing chunk file as the array's fill value, by design; the shard writer
writes every chunk (edge chunks padded), so here a missing one is damage. Arrays in the
writer's layout are read from their chunk files (``store.chunks.ChunkFiles``: a missing
file, a wrong size or a Blosc frame cut short are caught there); any other layout goes
through zarr, with the chunk keys listed once per array through the array's own store
(local, fsspec or memory) to find the missing ones.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from paad_data.errors import ChunkError
from paad_data.store.chunks import ChunkFiles, chunk_error, chunk_rows


class ShardGroup:
    """A shard's zarr group whose arrays (``group[name]``) are ``ShardArray`` s; anything
    else (``attrs``, ``members``, ...) is the zarr group's."""

    def __init__(self, path: Path, group: Any) -> None:
        self.path = path
        self.zarr = group
        self._arrays: dict[str, ShardArray] = {}

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__") or name == "zarr":  # not yet set: unpickling
            raise AttributeError(name)
        return getattr(self.zarr, name)

    def __contains__(self, name: object) -> bool:
        return name in self.zarr

    def __getitem__(self, name: str) -> Any:
        found = self._arrays.get(name)
        if found is not None:
            return found
        import zarr

        node = self.zarr[name]
        if not isinstance(node, zarr.Array):
            return node
        found = self._arrays[name] = ShardArray(self.path / name, node)
        return found

    def arrays(self) -> Iterator[tuple[str, ShardArray]]:
        """``(name, array)`` for each array of the group, as zarr's ``Group.arrays``."""
        for name, _ in self.zarr.arrays():
            yield name, self[name]


class ShardArray:
    """One shard array, read by whole chunks along the first axis: ``array[sel]`` takes
    what zarr takes (an int, a slice, a tuple starting with one, ``...``) and gives what
    zarr gives (a numpy array, 0-d for one element); ``chunk(i)`` is chunk ``i``. A
    missing or undecodable chunk among those a read touches is a ``ChunkError``."""

    def __init__(self, folder: Path, array: Any) -> None:
        self.folder = folder
        self.zarr = array
        self.shape: tuple[int, ...] = tuple(int(v) for v in array.shape)
        self.chunks: tuple[int, ...] = tuple(int(v) for v in array.chunks)
        self.dtype: np.dtype[Any] = np.dtype(array.dtype)
        self.ndim = len(self.shape)
        self.chunk_len = max(self.chunks[0], 1) if self.ndim else 1
        self.count = -(-self.shape[0] // self.chunk_len) if self.ndim else 1
        self._files: ChunkFiles | None = None
        self._files_looked = False  # whether the array's zarr.json was read for ChunkFiles
        self._stored: frozenset[str] | None = None

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__") or name == "zarr":  # not yet set: unpickling
            raise AttributeError(name)
        return getattr(self.zarr, name)

    def __len__(self) -> int:
        return self.shape[0] if self.ndim else 0

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        whole = np.asarray(self[...])
        return whole if dtype is None else whole.astype(dtype)

    def rows(self, index: int) -> tuple[int, int]:
        """The rows (start, stop) chunk ``index`` holds."""
        return chunk_rows(index, self.chunk_len, self.shape[0])

    def chunk(self, index: int) -> np.ndarray:
        """Chunk ``index``, cut to the array's length; a ``ChunkError`` where it is missing
        or does not decode."""
        files = self._chunk_files()
        if files is not None:
            return files.read(index)
        rows = self.rows(index)
        missing = self._missing_key(index)
        if missing is not None:
            raise chunk_error(self.folder, index, rows, missing, None)
        try:
            return np.asarray(self.zarr[rows[0] : rows[1]])
        except Exception as err:  # zarr's codecs raise several types for a damaged chunk
            key = self._keys(index)[0]
            raise chunk_error(self.folder, index, rows, key, f"{type(err).__name__}: {err}"
                              ) from err

    def __getitem__(self, selection: Any) -> Any:
        if self.ndim == 0:
            return self.zarr[selection]
        first, rest = _first_axis(selection)
        n = self.shape[0]
        if isinstance(first, int | np.integer) and not isinstance(first, bool | np.bool_):
            row = int(first) + n if int(first) < 0 else int(first)
            if not 0 <= row < n:
                raise IndexError(f"{self.folder}: row {int(first)} of {n}")
            item = self.chunk(row // self.chunk_len)[row % self.chunk_len]
            return _as_array(item[rest] if rest else item, self.dtype)
        if isinstance(first, slice):
            start, stop, step = first.indices(n)
            picked = range(start, stop, step)
            if not picked:
                block = np.zeros((0, *self.shape[1:]), dtype=self.dtype)
                return block[(slice(None), *rest)] if rest else block
            c0 = min(picked) // self.chunk_len
            c1 = max(picked) // self.chunk_len
            whole = _joined([self.chunk(i) for i in range(c0, c1 + 1)])
            base = c0 * self.chunk_len
            out = (whole[start - base : stop - base] if step == 1
                   else whole[np.asarray(picked, dtype=np.int64) - base])
            return np.array(out[(slice(None), *rest)] if rest else out, copy=True)
        return np.array(_joined([self.chunk(i) for i in range(self.count)])[selection],
                        copy=True)

    def _chunk_files(self) -> ChunkFiles | None:
        if not self._files_looked:
            self._files = ChunkFiles.open(self.folder)
            self._files_looked = True
        return self._files

    def _keys(self, index: int) -> list[str]:
        """The chunk keys (relative to the array) of every chunk holding rows of chunk
        ``index`` (one, unless a sample is split across chunks)."""
        grid = [range(-(-s // max(c, 1))) for s, c in zip(self.shape[1:], self.chunks[1:],
                                                            strict=True)]
        encode = self.zarr.metadata.encode_chunk_key
        return [str(encode((index, *rest))) for rest in itertools.product(*grid)]

    def _missing_key(self, index: int) -> str | None:
        """The first of chunk ``index``'s keys that its store does not hold, or None; the
        store's keys are listed once, on the first call."""
        if self._stored is None:
            self._stored = frozenset(_list_keys(self.zarr))
        return next((k for k in self._keys(index) if k not in self._stored), None)


def _list_keys(array: Any) -> list[str]:
    """Every key under ``array`` in its store, relative to the array: one listing."""
    from zarr.core.sync import sync

    store, path = array.store_path.store, str(array.store_path.path).strip("/")
    prefix = f"{path}/" if path else ""

    async def collect() -> list[str]:
        return [k[len(prefix):] async for k in store.list_prefix(prefix)]

    found: list[str] = sync(collect())
    return found


def _first_axis(selection: Any) -> tuple[Any, tuple[Any, ...]]:
    """``selection`` as (its first-axis part, the rest); ``...`` or anything but an int
    or a slice first is taken as a selection of the whole array (returned as it is)."""
    if isinstance(selection, tuple):
        if not selection or selection[0] is Ellipsis:
            return selection, ()
        return selection[0], tuple(selection[1:])
    return selection, ()


def _joined(blocks: list[np.ndarray]) -> np.ndarray:
    return blocks[0] if len(blocks) == 1 else np.concatenate(blocks)


def _as_array(value: Any, dtype: np.dtype[Any]) -> np.ndarray:
    """One element as zarr returns it: a numpy array (0-d for a scalar), not a view."""
    if isinstance(value, np.ndarray):
        return np.array(value, copy=True)
    out = np.empty((), dtype=dtype)
    out[()] = value
    return out


__all__ = ["ChunkError", "ShardArray", "ShardGroup"]
