"""Split files (``DATASET/splits/<name>/{train,test,val}.parquet``): read one and check
its columns, in one place for every reader (training, evaluation, preview, export,
validation)."""

from __future__ import annotations

import dataclasses
import json
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from paad_data import names
from paad_data.errors import DatasetError, SplitError
from paad_data.store.layout import index_path, open_shard, require_dataset

log = logging.getLogger(__name__)

SPLIT_COLUMNS = (names.COL_SHARD, names.COL_ROW, names.COL_DAY, names.COL_FLIP, names.COL_WEIGHT)


def read_split_table(split_file: Path, columns: Sequence[str] = SPLIT_COLUMNS) -> Any:
    """The split file as a pyarrow Table, once it has ``columns``; SplitError (one line,
    naming the file) when it is missing, unreadable or lacks one."""
    import pyarrow.parquet as pq

    if not split_file.is_file():
        raise SplitError(f"{split_file}: no such split file; run `paad-data split` first")
    try:
        table = pq.read_table(split_file)
    except Exception as err:  # pyarrow raises several unrelated types for damaged files
        raise SplitError(f"{split_file}: unreadable split file: {err}") from err
    missing = [c for c in columns if c not in table.column_names]
    if missing:
        raise SplitError(f"{split_file}: missing column(s) {', '.join(missing)}; "
                         "not a split file of this paad-data (rerun `paad-data split`)")
    return table


def rows_table(dataset: Path, split_file: Path | None) -> Any:
    """The rows a reader draws from, with at least shard, row and flip: those of
    ``split_file``, or every row of the index, unmirrored, when none is given."""
    import pyarrow as pa

    from paad_data.store.layout import read_index

    if split_file is None:
        index = read_index(dataset)
        return index.append_column(names.COL_FLIP, pa.array(np.zeros(index.num_rows, bool)))
    require_dataset(dataset)
    return read_split_table(Path(split_file), (names.COL_SHARD, names.COL_ROW, names.COL_FLIP))


@dataclass(frozen=True)
class SplitRows:
    """A split file with each row's shard, row, flip, weight, day and (T,) label."""

    path: Path
    shards: tuple[str, ...]
    shard_id: npt.NDArray[np.int32]
    row: npt.NDArray[np.int64]
    flip: npt.NDArray[np.bool_]
    weight: npt.NDArray[np.float32]
    day: npt.NDArray[np.str_]
    label: npt.NDArray[np.uint8]

    def __len__(self) -> int:
        return len(self.row)

    def subset(self, positions: npt.NDArray[np.int64]) -> SplitRows:
        """The rows at ``positions`` only (same shards), e.g. one rank's share of a split."""
        return dataclasses.replace(
            self, shard_id=self.shard_id[positions], row=self.row[positions],
            flip=self.flip[positions], weight=self.weight[positions], day=self.day[positions],
            label=self.label[positions],
        )


def read_split(dataset: Path, split_file: Path) -> SplitRows:
    """Read a split file and the labels of its rows from the shards (one read per shard)."""
    require_dataset(dataset)
    table = read_split_table(split_file)
    if table.num_rows == 0:
        raise SplitError(f"{split_file}: the split file has no rows")
    shard_col = np.asarray(table.column(names.COL_SHARD).to_pylist(), dtype=object)
    shards, shard_id = np.unique(shard_col, return_inverse=True)
    row = table.column(names.COL_ROW).to_numpy().astype(np.int64)
    label = np.zeros((len(row), names.HORIZON), dtype=np.uint8)
    for i, shard in enumerate(shards.tolist()):
        labels = open_shard(dataset, shard)[names.ARR_LABEL]
        mine = shard_id == i
        if row[mine].min() < 0 or row[mine].max() >= labels.shape[0]:
            raise DatasetError(f"{split_file}: rows of shard {shard} run past its "
                               f"{labels.shape[0]} samples; the split is from another dataset")
        label[mine] = np.asarray(labels[:])[row[mine]]
    return SplitRows(
        path=split_file,
        shards=tuple(str(s) for s in shards.tolist()),
        shard_id=shard_id.astype(np.int32),
        row=row,
        flip=table.column(names.COL_FLIP).to_numpy(zero_copy_only=False).astype(bool),
        weight=table.column(names.COL_WEIGHT).to_numpy().astype(np.float32),
        day=np.asarray(table.column(names.COL_DAY).to_pylist(), dtype=str),
        label=label,
    )


@dataclass(frozen=True)
class StaleSplit:
    """A split made from an index other than the dataset's: ``made_from`` index rows then,
    ``index_rows`` now, and the recordings (and their shards) that have a row in the index
    but none in any of the split's files."""

    folder: Path
    made_from: int
    index_rows: int
    recordings: tuple[str, ...]
    shards: tuple[str, ...]

    def message(self, name: str) -> str:
        """One line: what the split ``name`` leaves out, and what to do."""
        head = (f"{self.folder}: split {name} was made from {self.made_from} index rows, the "
                f"index now has {self.index_rows}")
        if not self.recordings:
            return f"{head}; rerun `paad-data split` to make it from this index"
        shown = ", ".join(self.recordings[:5])
        if len(self.recordings) > 5:
            shown += f", ... ({len(self.recordings)} in all)"
        return (f"{head}: it does not cover {len(self.recordings)} recording(s) extracted "
                f"since: {shown}; rerun `paad-data split` to train and test on them")


def stale_split(folder: Path, index: Any) -> StaleSplit | None:
    """What the split in ``folder`` leaves out of ``index`` (a Table with at least shard and
    recording), or None where it was made from an index of as many rows (its
    ``summary.json`` ``index_rows``). Reads only the summary, then the split files' shard
    column. The published partition (import-paad, ``source`` in its summary) covers the
    imported shards by design and is never stale; a split without a summary cannot tell."""
    import pyarrow.parquet as pq

    try:
        summary = json.loads((folder / names.SPLIT_SUMMARY_FILE).read_text(encoding="utf-8"))
        made = summary["index_rows"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if not isinstance(made, int) or summary.get("source") or made == index.num_rows:
        return None
    covered: set[str] = set()
    for part in (names.SPLIT_TRAIN, names.SPLIT_TEST, names.SPLIT_VAL):
        path = folder / f"{part}.parquet"
        if path.is_file():
            try:
                table = pq.read_table(path, columns=[names.COL_SHARD])
            except Exception:  # unreadable: validate and the readers say so on their own
                return None
            covered.update(table[names.COL_SHARD].to_pylist())
    recording = dict(zip(index[names.COL_SHARD].to_pylist(),
                         index[names.COL_RECORDING].to_pylist(), strict=True))
    left = sorted(s for s in recording if s not in covered)
    return StaleSplit(folder, made, int(index.num_rows),
                      tuple(dict.fromkeys(str(recording[s]) for s in left)), tuple(left))


def warn_if_stale(dataset: Path, folder: Path) -> StaleSplit | None:
    """Log one warning where the split in ``folder`` leaves out recordings of ``dataset``'s
    index (``stale_split``); reads two columns of the index."""
    import pyarrow.parquet as pq

    try:
        index = pq.read_table(index_path(dataset), columns=[names.COL_SHARD,
                                                             names.COL_RECORDING])
    except Exception:  # a missing or damaged index is the readers' error to give
        return None
    stale = stale_split(folder, index)
    if stale is not None:
        log.warning("%s", stale.message(folder.name))
    return stale
