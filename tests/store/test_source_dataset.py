"""A dataset of stored frames (output.image = "source") against one of decoded frames
("raw", as datasets before format 3) made from the same recording: the source bytes bit
for bit, the same pixels through every reader, plain-zarr reading as documented, validate
on a damaged frame, checksums of the stored bytes, and old raw datasets still read."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import zarr

from paad_data import names
from paad_data.config import ExtractConfig
from paad_data.extraction.run import extract
from paad_data.interop.exporter import export_paad
from paad_data.model.chunks import plan_chunks
from paad_data.model.stream import ChunkStream
from paad_data.recording import open_recording
from paad_data.store import layout
from paad_data.store.frames import decode_frames
from paad_data.store.splits import read_split
from paad_data.store.validate import array_checksums, validate_dataset
from paad_data.synth import Knobs, write_recording
from paad_data.viz.preview import preview_dataset

CAMERA_TOPIC = ExtractConfig().topics.camera.topic


@pytest.fixture(scope="module")
def pair(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    root = tmp_path_factory.mktemp("source")
    knobs = Knobs(failure_every_s=6.0, weediness=0.9, draft_camera=True)
    rec = write_recording(root / "r.bag", fmt="bag", seed=5, minutes=0.4, day_index=0,
                          knobs=knobs)
    base = ExtractConfig()
    raw = dataclasses.replace(base, output=dataclasses.replace(base.output, image="raw"))
    # Both named "dataset" (preview titles name the folder).
    extract([rec], root / "source" / "dataset")
    extract([rec], root / "raw" / "dataset", raw)
    return rec, root / "source" / "dataset", root / "raw" / "dataset"


def _shard(dataset: Path) -> zarr.Group:
    (shard,) = layout.shards_dir(dataset).glob("*.zarr")
    return zarr.open_group(str(shard), mode="r")


def test_source_bytes_bit_for_bit_and_the_same_pixels(pair: tuple[Path, Path, Path]) -> None:
    rec, source, raw = pair
    with open_recording(rec) as r:
        jpegs = {bytes(m.msg.data) for m in r.messages([CAMERA_TOPIC])}
    stored = _shard(source)[names.ARR_IMAGE][:]
    pixels = _shard(raw)[names.ARR_IMAGE][:]
    assert stored.dtype == object and len(stored) == len(pixels) > 20
    assert all(bytes(b) in jpegs for b in stored)  # the recording's own bytes, not re-encoded
    assert np.array_equal(decode_frames(stored), pixels)  # the decoder extraction used
    for name in (names.ARR_PATH_IMAGE, names.ARR_PATH_XY, names.ARR_LIDAR, names.ARR_LABEL,
                 names.ARR_STAMP):
        assert np.array_equal(_shard(source)[name][:], _shard(raw)[name][:], equal_nan=True)
    assert json.loads((source / names.DATASET_META_FILE).read_text())[names.META_IMAGE] == "source"
    assert json.loads((raw / names.DATASET_META_FILE).read_text())[names.META_IMAGE] == "raw"
    size = sum(p.stat().st_size for p in layout.shards_dir(source).rglob("*") if p.is_file())
    raw_size = sum(p.stat().st_size for p in layout.shards_dir(raw).rglob("*") if p.is_file())
    assert raw_size > 5 * size


def test_plain_zarr_reading_as_documented(pair: tuple[Path, Path, Path]) -> None:
    """docs/dataset-format.md: zarr opens `image`; each element decodes in one line."""
    _, source, raw = pair
    (shard,) = layout.shards_dir(source).glob("*.zarr")
    files = zarr.open_group(str(shard), mode="r")["image"][0:32]
    rgb = np.stack([cv2.cvtColor(cv2.imdecode(np.frombuffer(b, np.uint8), cv2.IMREAD_COLOR),
                                 cv2.COLOR_BGR2RGB) for b in files])
    assert rgb.shape == (32, 240, 320, 3) and rgb.dtype == np.uint8
    assert np.array_equal(rgb, _shard(raw)[names.ARR_IMAGE][0:32])


def _split(dataset: Path) -> Path:
    """A train split of every row, plus every third row mirrored (one day: `split` would
    hold it out)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    index = pq.read_table(layout.index_path(dataset))
    mirrored = index.take(pa.array(np.arange(0, index.num_rows, 3)))
    table = pa.concat_tables([index, mirrored])
    flip = [False] * index.num_rows + [True] * mirrored.num_rows
    table = table.append_column(names.COL_FLIP, pa.array(flip))
    table = table.append_column(names.COL_WEIGHT, pa.array(np.ones(table.num_rows, np.float32)))
    folder = dataset / names.SPLITS_DIR / "t"
    folder.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, folder / "train.parquet")
    return folder / "train.parquet"


def test_the_loader_gives_the_same_batches(pair: tuple[Path, Path, Path]) -> None:
    _, source, raw = pair
    got = {}
    for name, dataset in (("source", source), ("raw", raw)):
        rows = read_split(dataset, _split(dataset))
        assert rows.flip.any()  # mirrored rows: decoded, then flipped
        stream = ChunkStream(dataset, rows, (names.ARR_IMAGE, names.ARR_LIDAR), batch_size=8,
                             shuffle=True, seed=1)
        lengths = dict.fromkeys(range(len(rows.shards)), 32)
        assert len(plan_chunks(rows, lengths)) == len(stream.units)
        got[name] = [b[names.ARR_IMAGE].numpy() for b in stream.batches(0, 0, 1)]
    assert len(got["source"]) == len(got["raw"])
    for a, b in zip(got["source"], got["raw"], strict=True):
        assert np.array_equal(a, b)


def test_preview_and_export_read_stored_frames(pair: tuple[Path, Path, Path],
                                               tmp_path: Path) -> None:
    _, source, raw = pair
    pictures = {}
    for name, dataset in (("source", source), ("raw", raw)):
        preview_dataset(dataset, tmp_path / f"{name}.png", n=4, seed=3)
        pictures[name] = cv2.imread(str(tmp_path / f"{name}.png"))
    assert np.array_equal(pictures["source"], pictures["raw"])
    result = export_paad(source, tmp_path / "out")
    files = sorted(result.images_dir.iterdir())
    assert files and all(f.suffix == ".jpg" for f in files)  # the stored JPEGs, as they are
    stored = {bytes(b) for b in _shard(source)[names.ARR_IMAGE][:]}
    assert all(f.read_bytes() in stored for f in files)
    raw_result = export_paad(raw, tmp_path / "out-raw")
    assert all(f.suffix == ".png" for f in raw_result.images_dir.iterdir())


def _damaged_copy(source: Path, copy: Path) -> Path:
    """A copy of ``source`` whose row 33 (the second item of the image array's chunk 1) is
    a JPEG cut after its headers (zeros after byte 400, the item's length kept); the
    shard's folder returned."""
    import shutil

    shutil.copytree(source, copy)
    (shard,) = layout.shards_dir(copy).glob("*.zarr")
    chunk = shard / "image" / "c" / "1"
    data = bytearray(chunk.read_bytes())
    first = int.from_bytes(data[4:8], "little")
    at = 8 + first + 4
    size = int.from_bytes(data[8 + first : at], "little")
    data[at + 400 : at + size] = b"\x00" * (size - 400)
    chunk.write_bytes(bytes(data))
    return shard


def test_validate_names_a_damaged_frame(pair: tuple[Path, Path, Path], tmp_path: Path) -> None:
    _, source, _ = pair
    assert validate_dataset(source).ok
    copy = tmp_path / "ds"
    shard = _damaged_copy(source, copy)
    problems = validate_dataset(copy).problems
    assert any(f"{shard}/image: stored frame(s) that do not decode at row(s) 33" in p
               for p in problems), problems


def test_checksums_hash_the_stored_bytes(pair: tuple[Path, Path, Path]) -> None:
    import hashlib

    _, source, raw = pair
    sums, raw_sums = array_checksums(source), array_checksums(raw)
    (shard,) = sums
    digest = hashlib.sha256()
    for b in _shard(source)[names.ARR_IMAGE][:]:
        digest.update(len(b).to_bytes(8, "little") + bytes(b))
    assert sums[shard][names.ARR_IMAGE]["sha256"] == digest.hexdigest()
    assert sums[shard][names.ARR_LIDAR] == raw_sums[shard][names.ARR_LIDAR]


def test_a_format_2_raw_dataset_is_still_read(pair: tuple[Path, Path, Path],
                                              tmp_path: Path) -> None:
    import shutil

    _, _, raw = pair
    old = tmp_path / "old"
    shutil.copytree(raw, old)
    meta = json.loads((old / names.DATASET_META_FILE).read_text())
    meta.pop(names.META_IMAGE)
    meta["format_version"] = 2
    (old / names.DATASET_META_FILE).write_text(json.dumps(meta))
    assert validate_dataset(old).ok
    rows = read_split(old, _split(old))
    stream = ChunkStream(old, rows, (names.ARR_IMAGE,), batch_size=8, shuffle=False)
    assert next(iter(stream.batches(0, 0, 1)))[names.ARR_IMAGE].shape[1:] == (240, 320, 3)
    preview_dataset(old, tmp_path / "p.png", n=2)
    # `extract --force` converts it: the same recording, now stored frames.
    rec = Path(_shard(raw).attrs[names.ATTR_RECORDING]["path"])
    extract([rec], old, force=True)
    assert _shard(old)[names.ARR_IMAGE].dtype == object
    assert json.loads((old / names.DATASET_META_FILE).read_text())["format_version"] == 3


def test_every_reader_names_the_shard_and_row_of_a_damaged_frame(
        pair: tuple[Path, Path, Path], tmp_path: Path) -> None:
    import paad_data
    from paad_data.errors import DatasetError

    _, source, _ = pair
    copy = tmp_path / "ds"
    shard = _damaged_copy(source, copy)
    named = f"{shard}: row 33: .*does not decode.*paad-data validate"
    ds = paad_data.open_dataset(copy)
    position = next(i for i, r in enumerate(ds.index.to_pylist()) if r["row"] == 33)
    with pytest.raises(DatasetError, match=named):
        ds[position]
    assert ds[position - 1][names.ARR_IMAGE].shape == (240, 320, 3)  # the others still read
    with pytest.raises(DatasetError, match=named):
        export_paad(copy, tmp_path / "out")
    assert not list((tmp_path / "out").glob("*.csv"))  # no export that looks complete
    with pytest.raises(DatasetError, match=named):
        preview_dataset(copy, tmp_path / "p.png", n=len(ds), seed=0)
    rows = read_split(copy, _split(copy))
    for normalise in (False, True):  # uint8 batches, and frames normalised as gathered
        stream = ChunkStream(copy, rows, (names.ARR_PATH_IMAGE, names.ARR_IMAGE), batch_size=8,
                             shuffle=True, seed=1, normalise=normalise)
        with pytest.raises(DatasetError, match=named):
            list(stream.batches(0, 0, 1))
