"""``paad-data validate``: check a dataset folder against its format, gathering every problem.

Problems make the dataset invalid (the CLI exits non-zero); warnings (a leftover temporary
shard of an interrupted run, a shard not yet indexed) do not. ``array_checksums`` hashes
each array's decoded contents, so two extractions can be compared whatever their codecs.
"""

from __future__ import annotations

import hashlib
import logging
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from paad_data import names
from paad_data.errors import ChunkError, DatasetError, SplitError
from paad_data.resources import load_json_schema
from paad_data.store.frames import SOURCE, frame_decodes, frame_size, image_kind
from paad_data.store.layout import (
    index_path,
    quiet_vlen_warning,
    read_dataset_meta,
    shard_path,
    shards_dir,
)
from paad_data.store.shard import ShardArray, ShardGroup
from paad_data.store.splits import read_split_table, stale_split

log = logging.getLogger(__name__)

META_FORMAT_VERSION = "format_version"  # key of dataset.json
SPLIT_FILES = (names.SPLIT_TRAIN, names.SPLIT_TEST, names.SPLIT_VAL)
_DTYPES: dict[str, Any] = {
    names.ARR_IMAGE: np.uint8, names.ARR_PATH_IMAGE: np.uint8, names.ARR_PATH_XY: np.float32,
    names.ARR_LIDAR: np.float32, names.ARR_LABEL: np.uint8, names.ARR_STAMP: np.int64,
}
_INDEX_TYPES = {
    names.COL_SHARD: "string", names.COL_ROW: "int64", names.COL_STAMP: "int64",
    names.COL_RECORDING: "string", names.COL_DAY: "string", names.COL_ANOMALOUS: "bool",
    names.COL_FIRST_FAILURE: "int8", names.COL_RECORDING_START: "int64",
}


@dataclass
class ValidationReport:
    """What ``validate_dataset`` found: problems make the dataset invalid, warnings do not."""

    dataset: Path
    problems: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    shards: int = 0
    samples: int = 0
    split_folders: list[str] = field(default_factory=list)
    schema_checked: bool = False

    @property
    def ok(self) -> bool:
        return not self.problems

    def to_dict(self) -> dict[str, Any]:
        return {
            "dataset": str(self.dataset), "ok": self.ok, "problems": self.problems,
            "warnings": self.warnings, "shards": self.shards, "samples": self.samples,
            "split_folders": self.split_folders, "schema_checked": self.schema_checked,
        }


@dataclass(frozen=True)
class ShardFacts:
    """What the index is checked against: one shard's per-sample values and attributes."""

    n: int
    stamp_ns: npt.NDArray[np.int64]
    anomalous: npt.NDArray[np.bool_]
    first_failure: npt.NDArray[np.int64]
    attrs: dict[str, Any]


def require_valid(report: ValidationReport) -> None:
    """Raise a DatasetError naming the count of problems unless ``report`` is clean."""
    if report.problems:
        raise DatasetError(
            f"{report.dataset}: {len(report.problems)} problem(s) found; first: "
            f"{report.problems[0]}"
        )


def validate_dataset(dataset: Path) -> ValidationReport:
    """Check every file of ``dataset``: metadata, shards, index, splits. Never raises for a
    problem inside the dataset; only a missing folder is an immediate error."""
    if not dataset.is_dir():
        raise DatasetError(f"{dataset}: no dataset folder here; check the path")
    report = ValidationReport(dataset=dataset)
    _check_meta(dataset, report)
    facts = _check_shards(dataset, report)
    index = _check_index(dataset, facts, report)
    if index is not None:
        _check_splits(dataset, index, report)
    for line in report.problems:
        log.debug("problem: %s", line)
    return report


def _check_meta(dataset: Path, report: ValidationReport) -> None:
    path = dataset / names.DATASET_META_FILE
    try:
        meta = read_dataset_meta(dataset)
    except ValueError as err:
        report.problems.append(f"{path}: not valid JSON: {err}")
        return
    if not meta:
        report.problems.append(f"{path}: missing; rerun `paad-data extract`")
        return
    if meta.get(META_FORMAT_VERSION) not in names.READABLE_FORMAT_VERSIONS:
        report.problems.append(
            f"{path}: format version {meta.get(META_FORMAT_VERSION)!r}, expected "
            f"{names.DATASET_FORMAT_VERSION} (or 2, raw images): extract again with this "
            "paad-data"
        )
    report.problems.extend(f"{path}: {p}" for p in schema_problems(meta))
    report.schema_checked = True
    left = meta.get(names.META_LEFT_OUT)
    if isinstance(left, list) and left:
        shown = ", ".join(map(str, left[:5])) + (f" and {len(left) - 5} more"
                                                 if len(left) > 5 else "")
        report.warnings.append(
            f"{path}: an interrupted extract did not extract {len(left)} of the recordings "
            f"it was given: {shown}; rerun it to finish")


def schema_problems(instance: dict[str, Any]) -> list[str]:
    """Every way ``instance`` (dataset.json) fails ``schemas/dataset.schema.json``."""
    import jsonschema

    validator = jsonschema.Draft202012Validator(load_json_schema("dataset.schema.json"))
    found = sorted(validator.iter_errors(instance), key=lambda e: list(map(str, e.path)))
    return [f"{'.'.join(map(str, e.path)) or '(top level)'}: {e.message}" for e in found]


def _shard_names(dataset: Path, report: ValidationReport) -> list[str]:
    """Complete shards on disk; leftover temporary ones are warned about, never counted."""
    folder = shards_dir(dataset)
    if not folder.is_dir():
        report.problems.append(f"{folder}: missing; rerun `paad-data extract`")
        return []
    found = []
    for entry in sorted(folder.iterdir()):
        if entry.name.startswith(names.ASIDE_PREFIX):
            report.warnings.append(
                f"{entry}: a shard moved aside by an interrupted replacement; rerun "
                "`paad-data extract` to restore it or remove it (do not delete it by hand)"
            )
        elif entry.name.startswith(names.TMP_PREFIX):
            report.warnings.append(
                f"{entry}: leftover of an interrupted extraction, not counted as data; "
                "rerun `paad-data extract` or delete it"
            )
        elif entry.name.endswith(names.SHARD_SUFFIX) and entry.is_dir():
            found.append(entry.name[: -len(names.SHARD_SUFFIX)])
        else:
            report.warnings.append(f"{entry}: not a shard ({names.SHARD_SUFFIX} folder); ignored")
    return found


def _check_shards(dataset: Path, report: ValidationReport) -> dict[str, ShardFacts]:
    import zarr

    quiet_vlen_warning()
    facts: dict[str, ShardFacts] = {}
    for shard in _shard_names(dataset, report):
        path = shard_path(dataset, shard)
        try:
            group = ShardGroup(path, zarr.open_group(str(path), mode="r"))
        except Exception as err:  # zarr raises several types for damaged metadata
            report.problems.append(f"{path}: unreadable shard: {err}")
            continue
        got = _check_one_shard(path, group, report.problems)
        if got is not None:
            facts[shard] = got
            report.shards += 1
    return facts


def _expected_tail(attrs: dict[str, Any], source: bool = False
                   ) -> dict[str, tuple[int, ...]]:
    """Per-sample shapes, from the shard's stored config where it changes them."""
    config = attrs.get(names.ATTR_CONFIG) or {}
    camera = config.get("camera") or {}
    height = int(camera.get("height_px", names.IMAGE_H))
    width = int(camera.get("width_px", names.IMAGE_W))
    crop = int(camera.get("crop_top", names.CROP_TOP))
    points = int(camera.get("n_path_points", names.N_PATH_POINTS))
    lidar = (config.get("topics") or {}).get("lidar") or {}
    beams = int(lidar.get("n_beams", names.N_LIDAR_BEAMS))
    horizon = int((config.get("sampling") or {}).get("horizon", names.HORIZON))
    return {
        names.ARR_IMAGE: () if source else (height, width, 3),
        names.ARR_PATH_IMAGE: (height - crop, width),
        names.ARR_PATH_XY: (points, 2), names.ARR_LIDAR: (beams,),
        names.ARR_LABEL: (horizon,), names.ARR_STAMP: (),
    }


def _check_one_shard(path: Path, group: Any, problems: list[str]) -> ShardFacts | None:
    """Arrays, shapes, dtypes, chunks and the per-sample invariants of one shard."""
    attrs = dict(group.attrs)
    before = len(problems)
    required = (names.ATTR_RECORDING, names.ATTR_DAY, names.ATTR_START_NS, names.ATTR_N_SAMPLES)
    problems.extend(f"{path}: attribute {a!r} missing" for a in required if a not in attrs)
    source = names.ARR_IMAGE in group and image_kind(group[names.ARR_IMAGE]) == SOURCE
    arrays = _check_layout(path, group, _expected_tail(attrs, source), problems)
    if len(problems) > before or not arrays:
        return None
    n = int(arrays[names.ARR_STAMP].shape[0])
    if attrs.get(names.ATTR_N_SAMPLES) != n:
        problems.append(f"{path}: attribute n_samples {attrs.get(names.ATTR_N_SAMPLES)} != {n}")
    return _check_contents(path, arrays, attrs, problems)


def _check_layout(
    path: Path, group: Any, tails: dict[str, tuple[int, ...]], problems: list[str]
) -> dict[str, Any]:
    """The shard's arrays by name, after checking each one's dtype, shape and chunks."""
    arrays: dict[str, Any] = {}
    for name in names.SHARD_ARRAYS:
        try:
            arrays[name] = group[name]
        except KeyError:
            problems.append(f"{path}: array {name!r} missing")
    for name, arr in arrays.items():
        where = f"{path}/{name}"
        if name == names.ARR_IMAGE and image_kind(arr) == SOURCE:
            if arr.dtype != np.dtype(object):
                problems.append(f"{where}: dtype {arr.dtype}, expected uint8 pixels or "
                                "variable-length bytes (stored JPEG/PNG files)")
        elif arr.dtype != np.dtype(_DTYPES[name]):
            problems.append(f"{where}: dtype {arr.dtype}, expected {np.dtype(_DTYPES[name])}")
        if arr.ndim == 0 or tuple(arr.shape[1:]) != tails[name]:
            problems.append(f"{where}: shape {tuple(arr.shape)}, expected (N, *{tails[name]})")
        elif tuple(arr.chunks[1:]) != tuple(arr.shape[1:]):
            problems.append(f"{where}: chunks {arr.chunks} split a sample; chunk axis 0 only")
    lengths = {name: int(arr.shape[0]) for name, arr in arrays.items() if arr.ndim}
    if len(set(lengths.values())) > 1:
        problems.append(f"{path}: arrays disagree on the sample count: {lengths}")
    return arrays


def _check_contents(
    path: Path, arrays: dict[str, ShardArray], attrs: dict[str, Any], problems: list[str]
) -> ShardFacts | None:
    """Every chunk of every array there and decoding (each read once); stamps increasing,
    labels 0/1 and monotone, NaN only past the plan's end, path image 0/255, stored frames
    that decode; returns what the index is checked against, or None where the stamps or
    labels cannot be read whole."""
    whole: dict[str, list[npt.NDArray[Any]]] = {
        names.ARR_STAMP: [], names.ARR_LABEL: [], names.ARR_PATH_XY: []}
    path_image = _PathImageCheck()
    frames = (_FrameCheck(_expected_tail(attrs)[names.ARR_IMAGE])
              if image_kind(arrays[names.ARR_IMAGE]) == SOURCE else None)
    visits: dict[str, Callable[[int, npt.NDArray[Any]], None] | None] = {
        **{name: lambda _, block, kept=kept: kept.append(block) for name, kept in whole.items()},
        names.ARR_PATH_IMAGE: path_image.visit, names.ARR_LIDAR: None,
        names.ARR_IMAGE: frames.visit if frames is not None else None,
    }
    complete = {name: _scan(path, arrays[name], visit, problems)
                for name, visit in visits.items()}
    problems.extend(path_image.problems(path))
    if frames is not None:
        problems.extend(frames.problems(path))
    if complete[names.ARR_PATH_XY]:
        xy_nan = np.isnan(_joined(whole[names.ARR_PATH_XY], arrays[names.ARR_PATH_XY])
                          ).any(axis=2)
        gaps = np.flatnonzero((xy_nan[:, :-1] & ~xy_nan[:, 1:]).any(axis=1))
        if len(gaps):
            problems.append(f"{path}/path_xy: NaN before the end of the plan at row(s) "
                            f"{_rows(gaps)}")
    if not (complete[names.ARR_STAMP] and complete[names.ARR_LABEL]):
        return None
    stamp = np.asarray(_joined(whole[names.ARR_STAMP], arrays[names.ARR_STAMP]),
                       dtype=np.int64)
    back = np.flatnonzero(np.diff(stamp) <= 0) + 1
    if len(back):
        problems.append(f"{path}/stamp_ns: not strictly increasing at row(s) {_rows(back)}")
    label = _joined(whole[names.ARR_LABEL], arrays[names.ARR_LABEL])
    if not np.isin(label, (0, 1)).all():
        problems.append(f"{path}/label: values other than 0 and 1")
    falls = np.flatnonzero((np.diff(label.astype(np.int16), axis=1) < 0).any(axis=1))
    if len(falls):
        problems.append(f"{path}/label: not monotone within the horizon (1 then 0) at "
                        f"row(s) {_rows(falls)}")
    anomalous: npt.NDArray[np.bool_] = np.asarray(label.astype(bool).any(axis=1))
    first = np.where(anomalous, label.argmax(axis=1), -1).astype(np.int64)
    return ShardFacts(
        n=len(stamp), stamp_ns=stamp, anomalous=anomalous, first_failure=first, attrs=attrs
    )


def _scan(path: Path, array: ShardArray, visit: Callable[[int, npt.NDArray[Any]], None] | None,
          problems: list[str]) -> bool:
    """Read every chunk of ``array`` once, giving each that decodes to ``visit`` (its first
    row, its rows); list the missing ones and those that do not decode (by chunk and
    rows) in ``problems``. True where every chunk was read."""
    missing: list[ChunkError] = []
    damaged: list[ChunkError] = []
    for i in range(array.count):
        try:
            block = array.chunk(i)
        except ChunkError as err:
            (missing if err.missing else damaged).append(err)
            continue
        if visit is not None:
            visit(array.rows(i)[0], block)
    where = f"{path}/{array.folder.name}"
    if missing:
        problems.append(f"{where}: no chunk file for chunk(s) {_chunks(missing)} (zarr would "
                        "read those rows as the fill value); rerun `paad-data extract "
                        "--force` for this recording")
    if damaged:
        problems.append(f"{where}: chunk(s) {_chunks(damaged)} do not decode "
                        f"({'' if len(damaged) == 1 else 'first: '}{damaged[0].detail}); "
                        "rerun `paad-data extract --force` for this recording")
    return not (missing or damaged)


def _chunks(errors: list[ChunkError], limit: int = 5) -> str:
    """``1 (rows 32-63), 4 (rows 128-159)``: the chunks of ``errors`` and their rows."""
    shown = ", ".join(f"{e.index} (rows {e.rows[0]}-{e.rows[1] - 1})" for e in errors[:limit])
    return f"{shown}, ... ({len(errors)} in all)" if len(errors) > limit else shown


def _joined(blocks: list[npt.NDArray[Any]], array: ShardArray) -> npt.NDArray[Any]:
    """The blocks of a whole array, end to end (an empty array for no samples)."""
    if not blocks:
        return np.zeros((0, *array.shape[1:]), dtype=array.dtype)
    return np.concatenate(blocks)


class _PathImageCheck:
    """Path images hold 0 and 255 only: the rows of the first chunk that holds others."""

    def __init__(self) -> None:
        self.bad: npt.NDArray[np.int64] | None = None

    def visit(self, start: int, block: npt.NDArray[Any]) -> None:
        if self.bad is not None:
            return
        bad = np.flatnonzero(((block != 0) & (block != 255)).reshape(len(block), -1).any(axis=1))
        if len(bad):
            self.bad = bad + start

    def problems(self, path: Path) -> list[str]:
        if self.bad is None:
            return []
        return [f"{path}/path_image: values other than 0 and 255 at row(s) {_rows(self.bad)}"]


class _FrameCheck:
    """Every stored frame of a source shard is a JPEG or PNG of the shard's size that
    decodes (``frames.frame_decodes``: the whole compressed stream, at 1/8 scale)."""

    def __init__(self, shape: tuple[int, ...]) -> None:
        self.want = (shape[1], shape[0])
        self.bad: list[int] = []
        self.wrong: list[int] = []

    def visit(self, start: int, block: npt.NDArray[Any]) -> None:
        for k, item in enumerate(block):
            data = bytes(item)
            size = frame_size(data)
            if size is None or not frame_decodes(data):
                self.bad.append(start + k)
            elif size != self.want:
                self.wrong.append(start + k)

    def problems(self, path: Path) -> list[str]:
        out = []
        if self.bad:
            out.append(f"{path}/image: stored frame(s) that do not decode at row(s) "
                       f"{_rows(np.asarray(self.bad))}; rerun `paad-data extract --force` "
                       "for this recording")
        if self.wrong:
            out.append(f"{path}/image: stored frame(s) not {self.want[0]} x {self.want[1]} at "
                       f"row(s) {_rows(np.asarray(self.wrong))}")
        return out


def _check_index(
    dataset: Path, facts: dict[str, ShardFacts], report: ValidationReport
) -> Any | None:
    """The index's columns and each row against its shard; the index table, or None."""
    import pyarrow.parquet as pq

    path = index_path(dataset)
    if not path.is_file():
        report.problems.append(f"{path}: missing; the extraction did not finish: rerun it")
        return None
    try:
        table = pq.read_table(path)
    except Exception as err:  # pyarrow raises several unrelated types for damaged files
        report.problems.append(f"{path}: unreadable: {err}")
        return None
    missing = [c for c in names.INDEX_COLUMNS if c not in table.column_names]
    if missing:
        report.problems.append(f"{path}: column(s) {', '.join(missing)} missing")
        return None
    for col, kind in _INDEX_TYPES.items():
        got = str(table.schema.field(col).type)
        if got.replace("large_", "") != kind:
            report.problems.append(f"{path}: column {col} is {got}, expected {kind}")
    report.samples = table.num_rows
    columns = {c: np.asarray(table[c].to_pylist(), dtype=object) for c in names.INDEX_COLUMNS}
    shards = columns[names.COL_SHARD]
    for name in sorted(set(shards.tolist())):
        sel = np.flatnonzero(shards == name)
        where = f"{path}: shard {name}"
        if str(name).startswith(names.TMP_PREFIX):
            report.problems.append(f"{where}: a temporary shard is counted as data")
        elif name not in facts:
            report.problems.append(
                f"{where}: {len(sel)} row(s) point at a missing or invalid shard"
            )
        else:
            rows = {c: v[sel] for c, v in columns.items()}
            report.problems.extend(f"{where}: {p}" for p in _index_rows(rows, facts[name]))
    for name in sorted(set(facts) - set(shards.tolist())):
        report.warnings.append(f"{shard_path(dataset, name)}: complete shard not in the index "
                               "(an interrupted extraction?); rerun `paad-data extract`")
    return table


def _index_rows(cols: dict[str, npt.NDArray[Any]], f: ShardFacts) -> list[str]:
    """How one shard's index rows disagree with the shard itself."""
    rows = cols[names.COL_ROW].astype(np.int64)
    out = (rows < 0) | (rows >= f.n)
    if out.any():
        return [f"row(s) {_rows(rows[out])} beyond its {f.n} samples"]
    problems = []
    if len(np.unique(rows)) != len(rows):
        problems.append("a sample is indexed twice")
    elif len(rows) != f.n:
        problems.append(f"{len(rows)} of its {f.n} samples indexed")
    start = f.attrs.get(names.ATTR_START_NS, -1)
    for label, got, want in (
        ("stamp_ns", cols[names.COL_STAMP].astype(np.int64), f.stamp_ns[rows]),
        ("anomalous (recomputed from label)", cols[names.COL_ANOMALOUS].astype(bool),
         f.anomalous[rows]),
        ("first_failure_step (recomputed from label)",
         cols[names.COL_FIRST_FAILURE].astype(np.int64), f.first_failure[rows]),
        ("recording_start_ns (shard start_ns)", cols[names.COL_RECORDING_START].astype(np.int64),
         np.full(len(rows), start, dtype=np.int64)),
    ):
        wrong = np.flatnonzero(got != want)
        if len(wrong):
            problems.append(f"{label} disagrees with the shard at row(s) {_rows(rows[wrong])}")
    rec_name = (f.attrs.get(names.ATTR_RECORDING) or {}).get("name")
    for col, want_value in ((names.COL_DAY, f.attrs.get(names.ATTR_DAY)),
                            (names.COL_RECORDING, rec_name)):
        values = sorted(set(cols[col].tolist()))
        if want_value is not None and values != [want_value]:
            problems.append(f"{col} {values} differs from the shard's {want_value!r}")
    return problems


def _split_folders(dataset: Path, report: ValidationReport) -> Iterator[Path]:
    root = dataset / names.SPLITS_DIR
    if not root.is_dir():
        return
    for folder in sorted(p for p in root.rglob("*") if p.is_dir()):
        parts = folder.relative_to(root).parts
        tmp = [i for i, part in enumerate(parts) if part.startswith(names.TMP_PREFIX)]
        if tmp:
            if tmp[0] == len(parts) - 1:  # warn once, at the outermost temporary folder
                report.warnings.append(f"{folder}: leftover of an interrupted split; delete it")
            continue
        if any((folder / f"{s}.parquet").is_file() for s in SPLIT_FILES):
            yield folder


def _check_splits(dataset: Path, index: Any, report: ValidationReport) -> None:
    """Each split file's rows exist in the index; no day in two splits of one folder; a
    warning for a split made from an older index (recordings extracted since: left out)."""
    keys = {
        (s, int(r)): (int(t), bool(a))
        for s, r, t, a in zip(
            index[names.COL_SHARD].to_pylist(), index[names.COL_ROW].to_pylist(),
            index[names.COL_STAMP].to_pylist(), index[names.COL_ANOMALOUS].to_pylist(),
            strict=True,
        )
    }
    want_cols = [*names.INDEX_COLUMNS, names.COL_FLIP, names.COL_WEIGHT]
    for folder in _split_folders(dataset, report):
        report.split_folders.append(str(folder.relative_to(dataset / names.SPLITS_DIR)))
        day_sets: dict[str, set[str]] = {}
        for split in SPLIT_FILES:
            path = folder / f"{split}.parquet"
            if not path.is_file():
                continue
            try:
                table = read_split_table(path, want_cols)
            except SplitError as err:  # unreadable, or a column missing
                report.problems.append(str(err))
                continue
            day_sets[split] = set(table[names.COL_DAY].to_pylist())
            _check_split_rows(path, split, table, keys, report)
        stale = stale_split(folder, index)
        if stale is not None:  # the split is consistent, only older than the index
            report.warnings.append(stale.message(report.split_folders[-1]))
        splits = sorted(day_sets)
        for i, a in enumerate(splits):
            for b in splits[i + 1 :]:
                both = sorted(day_sets[a] & day_sets[b])
                if both:
                    report.problems.append(
                        f"{folder}: day(s) {', '.join(both)} in both {a} and {b}: the split "
                        "leaks a day; rerun `paad-data split`"
                    )


def _check_split_rows(
    path: Path, split: str, table: Any, keys: dict[tuple[str, int], tuple[int, bool]],
    report: ValidationReport,
) -> None:
    unknown = mismatch = 0
    for s, r, t, a in zip(
        table[names.COL_SHARD].to_pylist(), table[names.COL_ROW].to_pylist(),
        table[names.COL_STAMP].to_pylist(), table[names.COL_ANOMALOUS].to_pylist(), strict=True,
    ):
        known = keys.get((s, int(r)))
        if known is None:
            unknown += 1
        elif known != (int(t), bool(a)):
            mismatch += 1
    if unknown:
        report.problems.append(f"{path}: {unknown} row(s) reference samples not in the index; "
                               "rerun `paad-data split`")
    if mismatch:
        report.problems.append(f"{path}: {mismatch} row(s) disagree with the index on stamp_ns "
                               "or anomalous; rerun `paad-data split`")
    if split != names.SPLIT_TRAIN and any(table[names.COL_FLIP].to_pylist()):
        report.problems.append(f"{path}: mirrored rows in the {split} split, which stays untouched")
    weight = table[names.COL_WEIGHT].to_numpy(zero_copy_only=False)
    if not (np.isfinite(weight) & (weight > 0)).all():
        report.problems.append(f"{path}: weights must be finite and positive")


def array_sha256(array: ShardArray) -> str:
    """sha256 of an array's decoded contents in C order (independent of chunks and codecs);
    for a variable-length bytes array (stored frames), of each element's length (uint64,
    little-endian) and its stored bytes, in order. A ``ChunkError`` for a chunk that is
    missing or does not decode."""
    digest = hashlib.sha256()
    for i in range(array.count):
        block = array.chunk(i)
        if block.dtype == object:
            for item in block.ravel():
                data = bytes(item)
                digest.update(len(data).to_bytes(8, "little"))
                digest.update(data)
        else:
            digest.update(np.ascontiguousarray(block).tobytes())
    return digest.hexdigest()


def array_checksums(dataset: Path) -> dict[str, dict[str, dict[str, Any]]]:
    """``{shard: {array: {"sha256", "shape", "dtype"}}}`` for every complete shard; a
    ``ChunkError`` (naming shard, array, chunk and rows) for a chunk that is missing or
    does not decode: ``validate_dataset`` lists every such chunk."""
    import zarr

    quiet_vlen_warning()
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for shard in _shard_names(dataset, ValidationReport(dataset=dataset)):
        path = shard_path(dataset, shard)
        try:
            group = ShardGroup(path, zarr.open_group(str(path), mode="r"))
        except Exception as err:  # reported by validate_dataset as well
            raise DatasetError(f"{path}: unreadable shard: {err}") from err
        out[shard] = {
            name: {"sha256": array_sha256(arr), "shape": list(arr.shape), "dtype": str(arr.dtype)}
            for name, arr in sorted(group.arrays())
        }
    return out


def _rows(rows: npt.NDArray[np.integer[Any]], limit: int = 5) -> str:
    shown = ", ".join(str(int(r)) for r in rows[:limit])
    return f"{shown}, ... ({len(rows)} in all)" if len(rows) > limit else shown
