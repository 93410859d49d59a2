"""Training reads: the chunked shard loader against a loader in the reference's style.

Writes a synthetic dataset (zarr shards as the extractor writes them: chunks of 32, images
uncompressed, the other arrays blosc-lz4; images are smooth colour fields with sensor
noise) plus, for the reference-style loader, a CSV of text lists and one PNG per sample.
Then it times delivering normalised batches of 16 to the main process:

- chunked: ``ChunkStream`` over a paad-balanced train split (shuffled chunk order, shuffle
  buffer, flip rows mirrored), N workers that normalise (and jitter), ``prepare`` in the
  main process; the workers as threads (``ThreadLoader``, what ``paad-data train`` uses on
  a CPU) and as DataLoader processes (its choice on a GPU, where they do not normalise);
- reference: a map-style Dataset that parses the CSV row's text lists, reads the PNG, draws
  the path and normalises per item, with a shuffling DataLoader.

``--image source`` (the default) stores each frame as a JPEG (quality 90, about 18 KB, as
``output.image = "source"`` stores a recording's JPEGs), which the loader's workers decode;
``--image raw`` stores decoded uint8 frames (datasets before format 3); ``both`` times each.

``--s3`` also times the dataset on a local S3 server (moto on 127.0.0.1): the dataset is
committed to a bucket as ``extract`` commits it, then ``train``'s path is timed: the pull
into a ``--cache`` folder (cold, then warm: nothing changed), and the loader on the copy,
beside the loader on the local disk in the same run.

``--previous TREE`` times a git worktree of an earlier commit (``git worktree add /tmp/prev
COMMIT``) against this tree: each loader run in a fresh process on the same data, the two
trees interleaved, ``--repeat`` runs each. ``--train-epoch`` times one tiny-model CPU epoch
per kind of frames, ``--train-runs`` fresh processes each, interleaved (ABBA), medians.

Usage: python benchmarks/loader_bench.py [--samples 2400] [--workers 2] [--epochs 2]
       [--image source|raw|both] [--s3] [--previous TREE [--repeat 2]]
       [--train-epoch [--train-runs 3]]
"""

from __future__ import annotations

import argparse
import csv
import os
import resource
import shutil
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import torch
import zarr
from torch.utils.data import DataLoader, Dataset

from paad_data import names
from paad_data.config import OutputConfig
from paad_data.model.augment import Jitter, prepare
from paad_data.model.chunks import fields_for
from paad_data.model.loader import make_loader
from paad_data.model.stream import ChunkStream
from paad_data.render import render_path_image
from paad_data.store.frames import decode_frames
from paad_data.store.index import write_index
from paad_data.store.install import write_shard
from paad_data.store.layout import index_path, shard_path
from paad_data.store.splits import read_split


def synth_samples(rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    small = rng.integers(0, 255, (n, 8, 10, 3), dtype=np.uint8)
    image = np.stack([cv2.resize(s, (names.IMAGE_W, names.IMAGE_H)) for s in small])
    noise = rng.integers(-8, 9, (16, *image.shape[1:]), dtype=np.int16)  # a bank of noise
    image = np.clip(image + noise[rng.integers(0, 16, n)], 0, 255).astype(np.uint8)
    x = np.arange(1, 10, dtype=np.float32) * 0.2
    curve = rng.normal(0, 0.2, n).astype(np.float32)
    path_xy = np.stack([np.broadcast_to(x, (n, 9)), curve[:, None] * x**2], -1)
    anomalous = rng.random(n) < 0.1
    label = (anomalous[:, None] & (np.arange(10) >= 4)).astype(np.uint8)
    return {
        names.ARR_IMAGE: image,
        names.ARR_PATH_IMAGE: np.stack([render_path_image(p) for p in path_xy]),
        names.ARR_PATH_XY: path_xy.astype(np.float32),
        names.ARR_LIDAR: rng.uniform(0.1, 5.0, (n, names.N_LIDAR_BEAMS)).astype(np.float32),
        names.ARR_LABEL: label,
        names.ARR_STAMP: np.arange(n, dtype=np.int64) * 333_333_333,
        "anomalous": anomalous,
    }


OUTPUT = OutputConfig()  # the extractor's codecs: blosc-lz4, images uncompressed by default


JPEG_QUALITY = 90


def as_jpegs(images: np.ndarray) -> np.ndarray:
    """RGB frames as an object array of JPEG files (what a source dataset stores)."""
    out = np.empty(len(images), dtype=object)
    for i, image in enumerate(images):
        ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(image[:, :, ::-1]),
                               [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        assert ok
        out[i] = buf.tobytes()
    return out


def write_dataset(root: Path, n: int, shards: int, rng: np.random.Generator,
                  image: str = "raw") -> Path:
    """Shards (with the extractor's writer), the index and a train split (every row, plus
    each anomaly mirrored); ``image="source"``: frames stored as JPEG files."""
    per = n // shards
    for s in range(shards):
        data = synth_samples(rng, per)
        arrays = {key: data[key] for key in names.SHARD_ARRAYS}
        if image == "source":
            arrays[names.ARR_IMAGE] = as_jpegs(arrays[names.ARR_IMAGE])
        attrs = {names.ATTR_DAY: "2020-09-01", names.ATTR_START_NS: 0,
                 names.ATTR_N_SAMPLES: per, names.ATTR_RECORDING: {"name": f"s{s}"}}
        write_shard(root, f"s{s}", arrays, attrs, chunk_samples=OUTPUT.chunk_samples,
                    compressor=OUTPUT.compressor,
                    compressors={names.ARR_IMAGE: OUTPUT.image_compressor})
    write_index(root)
    train = pq.read_table(index_path(root))
    mirrored = train.filter(train[names.COL_ANOMALOUS])
    train = pa.concat_tables([train, mirrored])
    flip = [False] * (train.num_rows - mirrored.num_rows) + [True] * mirrored.num_rows
    train = train.append_column(names.COL_FLIP, pa.array(flip))
    train = train.append_column(names.COL_WEIGHT,
                                pa.array(np.ones(train.num_rows, np.float32)))
    split = root / names.SPLITS_DIR / names.DEFAULT_SPLIT_NAME
    split.mkdir(parents=True)
    pq.write_table(train, split / "train.parquet")
    return split / "train.parquet"


def write_reference_style(folder: Path, dataset: Path, n: int) -> Path:
    """A CSV of text lists (image file, path points, LiDAR ranges, labels) and PNGs."""
    folder.mkdir(parents=True)
    group = zarr.open_group(str(shard_path(dataset, "s0")), mode="r")
    n = min(n, group[names.ARR_IMAGE].shape[0])
    images = decode_frames(group[names.ARR_IMAGE][:n])
    xy = np.asarray(group[names.ARR_PATH_XY][:n])
    lidar = np.asarray(group[names.ARR_LIDAR][:n])
    label = np.asarray(group[names.ARR_LABEL][:n])
    table = folder / "labels.csv"
    with table.open("w", newline="") as f:
        writer = csv.writer(f)
        for i in range(n):
            name = f"{i:06d}.png"
            cv2.imwrite(str(folder / name), images[i][:, :, ::-1])
            writer.writerow([name, str(xy[i, :, 0].tolist()), str(xy[i, :, 1].tolist()),
                             str(lidar[i].tolist()), str(label[i].tolist())])
    return table


class ReferenceStyle(Dataset[dict[str, torch.Tensor]]):
    """Per item: parse text lists, read the PNG, draw the path, normalise (CPU, numpy)."""

    mean = np.array([0.485, 0.456, 0.406], np.float32)
    std = np.array([0.229, 0.224, 0.225], np.float32)

    def __init__(self, table: Path) -> None:
        self.folder = table.parent
        with table.open() as f:
            self.rows = list(csv.reader(f))

    def __len__(self) -> int:
        return len(self.rows)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        name, xs, ys, lidar_text, label_text = self.rows[i]
        image = cv2.imread(str(self.folder / name))[:, :, ::-1].astype(np.float32) / 255.0
        image = ((image - self.mean) / self.std).transpose(2, 0, 1)
        x = np.array([float(v) for v in xs.strip("[]").split(",")], np.float32)
        y = np.array([float(v) for v in ys.strip("[]").split(",")], np.float32)
        u = 160 - 460 * y / np.abs(x)
        v = 120 + 460 * 0.23 / np.abs(x)
        canvas = np.zeros((240, 320), np.uint8)
        pts = np.stack([u, v], 1).round().astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(canvas, [pts], False, 255, 6)
        path = canvas[112:].astype(np.float32)[None] / 255.0
        lidar = np.array([float(v) for v in lidar_text.strip("[]").split(",")], np.float32)
        lidar = np.clip(lidar, 0, 1.85) / 1.85
        label = np.array([float(v) for v in label_text.strip("[]").split(",")], np.float32)
        return {"image": torch.from_numpy(np.ascontiguousarray(image)),
                "path": torch.from_numpy(path), "lidar": torch.from_numpy(lidar),
                "label": torch.from_numpy(label)}


def _cpu_s() -> float:
    """CPU seconds of this process and of its finished (joined) children."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(
        resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def time_chunked(dataset: Path, split: Path, workers: int, epochs: int, jitter: bool,
                 kind: str, order: str = "uniform") -> tuple[list[float], float]:
    """Samples/s of each epoch, and CPU seconds per sample over all of them."""
    rows = read_split(dataset, split)
    stream = ChunkStream(dataset, rows, fields_for(("camera", "lidar"), "camera"),
                         batch_size=16, shuffle=True, seed=0, normalise=workers > 0,
                         jitter=Jitter() if jitter else None, order=order)
    cpu0 = _cpu_s()
    loader = make_loader(stream, workers=workers, kind=kind)
    gen = torch.Generator().manual_seed(0)
    rates, total = [], 0
    for _ in range(epochs):
        started, seen = time.perf_counter(), 0
        for batch in loader:
            inputs = prepare(batch, torch.device("cpu"), Jitter() if jitter else None, gen)
            seen += inputs.image.shape[0]
        rates.append(seen / (time.perf_counter() - started))
        total += seen
    del loader  # joins the workers, so their CPU time is counted
    return rates, (_cpu_s() - cpu0) / total


def time_decode(dataset: Path) -> float:
    """The decode alone, one thread: stored JPEG to RGB uint8 (``store.frames``), into a
    batch's frame; beside it cv2's decode + BGR to RGB (what it was before simplejpeg).
    Returns the first, CPU seconds per frame."""
    from paad_data.store.frames import decode_frame

    group = zarr.open_group(str(shard_path(dataset, "s0")), mode="r")
    files = list(group[names.ARR_IMAGE][: min(512, group[names.ARR_IMAGE].shape[0])])
    out = np.empty((names.IMAGE_H, names.IMAGE_W, 3), np.uint8)

    def cv2_decode(data: bytes, into: np.ndarray) -> None:
        bgr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
        cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB, dst=into)

    medians = {}
    for name, decode in (("store.frames.decode_frame", decode_frame),
                         ("cv2.imdecode + BGR to RGB", cv2_decode)):
        times = []
        for _ in range(5):
            started = time.thread_time()
            for data in files:
                decode(data, out)
            times.append((time.thread_time() - started) / len(files))
        medians[name] = sorted(times)[2]
        print(f"decode alone ({name}, into the batch, one thread): "
              f"{medians[name] * 1e3:.3f} CPU-ms per frame, median of 5")
    return medians["store.frames.decode_frame"]


def _chunked_elsewhere(tree: Path, dataset: Path, split: Path, workers: int, epochs: int,
                       jitter: bool, kind: str, order: str) -> tuple[list[float], float]:
    """``time_chunked`` in a fresh process, with the code of the git worktree ``tree``
    (this tree's, or a previous commit's checked out beside it): the same data, the same
    measurement, each tree's own loader."""
    import json
    import subprocess
    import sys

    code = ("import json, sys; from pathlib import Path; import loader_bench as b; "
            "r, c = b.time_chunked(Path(sys.argv[1]), Path(sys.argv[2]), int(sys.argv[3]), "
            "int(sys.argv[4]), sys.argv[5] == '1', sys.argv[6], sys.argv[7]); "
            "print('RESULT', json.dumps([r, c]))")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tree), str(tree / "benchmarks")])}
    done = subprocess.run(
        [sys.executable, "-c", code, str(dataset), str(split), str(workers), str(epochs),
         "1" if jitter else "0", kind, order],
        env=env, cwd=tree, check=True, capture_output=True, text=True)
    line = next(x for x in done.stdout.splitlines() if x.startswith("RESULT "))
    rates, cpu = json.loads(line.removeprefix("RESULT "))
    return [float(r) for r in rates], float(cpu)


def compare_trees(datasets: dict[str, tuple[Path, Path]], previous: Path, args: argparse.Namespace
                  ) -> None:
    """This tree's loader against ``previous``'s, interleaved (this, previous, previous,
    this, ...: drifts in the machine's load fall on both), each run a fresh process on
    the same datasets; the medians of ``--repeat`` runs each."""
    here = Path(__file__).resolve().parents[1]
    orders = ("uniform", "chunks") if args.order == "both" else (args.order,)
    for order in orders:
        for image, (dataset, split) in datasets.items():
            for spec in args.kinds.split(","):
                kind, jitter = spec.split("+")[0], spec.endswith("+jitter")
                runs: dict[str, list[tuple[list[float], float]]] = {"this": [], "prev": []}
                for r in range(args.repeat):
                    pair = ("this", "prev") if r % 2 == 0 else ("prev", "this")
                    for who in pair:
                        tree = here if who == "this" else previous
                        load = os.getloadavg()[0]
                        rates, cpu = _chunked_elsewhere(tree, dataset, split, args.workers,
                                                        args.epochs, jitter, kind, order)
                        runs[who].append((rates, cpu))
                        print(f"  {order} shuffle, {image} frames, {kind}"
                              f"{' + jitter' if jitter else ''}, {who} tree: "
                              f"{', '.join(f'{x:,.0f}' for x in rates)} samples/s per epoch; "
                              f"{cpu * 1e3:.3f} CPU-ms per sample (load {load:.1f} before, "
                              f"{os.getloadavg()[0]:.1f} after)")
                for who in ("this", "prev"):
                    best = [max(rates[1:] or rates) for rates, _ in runs[who]]
                    cpus = [cpu for _, cpu in runs[who]]
                    print(f"{order} shuffle, {image} frames, {args.workers} worker {kind}"
                          f"{' + jitter' if jitter else ''}, {who} tree"
                          f"{'' if who == 'this' else f' ({previous})'}: median over "
                          f"{args.repeat} runs of the best epoch after the first "
                          f"{float(np.median(best)):,.0f} samples/s; "
                          f"{float(np.median(cpus)) * 1e3:.3f} CPU-ms per sample")


def time_reference(table: Path, workers: int) -> tuple[float, float]:
    cpu0 = _cpu_s()
    loader = DataLoader(ReferenceStyle(table), batch_size=16, shuffle=True, num_workers=workers)
    started, seen = time.perf_counter(), 0
    for batch in loader:
        seen += batch["image"].shape[0]
    rate = seen / (time.perf_counter() - started)
    del loader
    return rate, (_cpu_s() - cpu0) / seen


def time_train_epoch(dataset: Path, split: Path, run: Path) -> float:
    """One epoch of the tiny PAAD model on the CPU (1 worker), scored on a 64-row test;
    returns the epoch's training seconds."""
    from paad_data.model.network import ModelConfig
    from paad_data.model.train import train
    from paad_data.model.train_config import TrainConfig

    table = pq.read_table(split)
    pq.write_table(table.slice(0, 64), split.with_name("test.parquet"))
    config = TrainConfig(dataset=dataset, split=split.parent, model=ModelConfig(arch="tiny"),
                         epochs=1, device="cpu", workers=1)
    record = train(config, run).history[-1]
    print(f"tiny PAAD, one CPU epoch of {table.num_rows} train rows: {record.train_s:.1f} s "
          f"({record.samples_per_s:,.0f} samples/s), with colour jitter, 1 worker")
    return float(record.train_s)


def compare_train_epochs(datasets: dict[str, tuple[Path, Path]], root: Path, runs: int
                         ) -> None:
    """``time_train_epoch`` on each kind of frames, ``runs`` times each, every run a fresh
    process (the same state: nothing warmed by a run before), the kinds interleaved in an
    ABBA order (source, raw, raw, source, ...) so a drift in the machine's load falls on
    both; the epoch's seconds, the child's CPU seconds, the load average around each."""
    import subprocess
    import sys

    here = Path(__file__).resolve().parent
    kinds = list(datasets)
    seconds: dict[str, list[float]] = {k: [] for k in kinds}
    cpu: dict[str, list[float]] = {k: [] for k in kinds}
    code = ("import sys; from pathlib import Path; import loader_bench as b; "
            "print('RESULT', b.time_train_epoch(Path(sys.argv[1]), Path(sys.argv[2]), "
            "Path(sys.argv[3])))")
    for r in range(runs):
        for image in kinds if r % 2 == 0 else kinds[::-1]:
            dataset, split = datasets[image]
            out = root / f"run-{image}-{r}"
            load = os.getloadavg()[0]
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            done = subprocess.run([sys.executable, "-c", code, str(dataset), str(split),
                                   str(out)], cwd=here, check=True, capture_output=True,
                                  text=True)
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            used = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
            line = next(x for x in done.stdout.splitlines() if x.startswith("RESULT "))
            seconds[image].append(float(line.split()[1]))
            cpu[image].append(used)
            print(f"  run {r + 1}, {image} frames: epoch {seconds[image][-1]:.1f} s, process "
                  f"CPU {used:.1f} s (load {load:.1f} before, {os.getloadavg()[0]:.1f} after)")
    for image in kinds:
        print(f"tiny PAAD CPU epoch, {image} frames: median {np.median(seconds[image]):.1f} s "
              f"of {', '.join(f'{x:.1f}' for x in seconds[image])}; process CPU median "
              f"{np.median(cpu[image]):.1f} s")


def time_s3(dataset: Path, split: Path, root: Path, workers: int, epochs: int) -> None:
    """The loader on local disk, then pull + loader from a local S3 server, in one run."""
    import sys
    import uuid

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "storage"))
    import moto_server

    server = moto_server.start()
    os.environ.update({"AWS_ENDPOINT_URL": server.endpoint, "AWS_ACCESS_KEY_ID": "bench",
                       "AWS_SECRET_ACCESS_KEY": "bench-secret",
                       "AWS_DEFAULT_REGION": "us-east-1"})
    try:
        import s3fs

        from paad_data.storage.dataset import RemoteDataset
        from paad_data.storage.session import Locations
        from paad_data.store.index import complete_shards

        bucket = f"bench-{uuid.uuid4().hex[:8]}"
        s3fs.S3FileSystem(skip_instance_cache=True).mkdir(bucket)
        url = f"s3://{bucket}/ds"
        store = RemoteDataset(url)
        t0 = time.perf_counter()
        for shard in complete_shards(dataset):
            store.push_shard(dataset / names.SHARDS_DIR / f"{shard}{names.SHARD_SUFFIX}", shard)
        rels = [p.relative_to(dataset).as_posix() for p in (dataset / names.SPLITS_DIR).rglob("*")
                if p.is_file()]
        store.put_files(dataset, [*rels, names.DATASET_META_FILE, names.INDEX_FILE])
        size = sum(p.stat().st_size for p in dataset.rglob("*") if p.is_file())
        print(f"committed to {url}: {size / 1e6:,.1f} MB in {time.perf_counter() - t0:.1f} s")
        print(f"load average before timing: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
        rates, cpu = time_chunked(dataset, split, workers, epochs, False, "threads")
        print(f"local disk: {', '.join(f'{r:,.0f}' for r in rates)} samples/s per epoch; "
              f"{cpu * 1e3:.2f} CPU-ms per sample")
        cache = root / "cache"
        for state in ("cold", "warm"):
            t0 = time.perf_counter()
            with Locations() as where:
                copy = where.dataset(url, cache=cache)
            pull = time.perf_counter() - t0
            print(f"pull from the S3 server into --cache ({state}): {pull:.2f} s "
                  f"({size / 1e6 / pull:,.0f} MB/s)")
        copy_split = copy / split.relative_to(dataset)
        rates, cpu = time_chunked(copy, copy_split, workers, epochs, False, "threads")
        print(f"S3 server, pulled copy: {', '.join(f'{r:,.0f}' for r in rates)} samples/s per "
              f"epoch; {cpu * 1e3:.2f} CPU-ms per sample")
        print(f"load average after: {os.getloadavg()[0]:.1f}")
    finally:
        server.stop()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=2400)
    parser.add_argument("--reference-samples", type=int, default=800)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--epochs", type=int, default=2)
    parser.add_argument("--keep", type=Path, help="write the data here and keep it")
    parser.add_argument("--order", choices=["uniform", "chunks", "both"], default="both",
                        help="the training shuffle timed (default: both, in turn)")
    parser.add_argument("--image", choices=("source", "raw", "both"), default="source",
                        help="how the frames are stored (default source: JPEG files)")
    parser.add_argument("--kinds", default="threads,threads+jitter,processes,processes+jitter",
                        help="comma-separated loaders to time (threads, processes, +jitter)")
    parser.add_argument("--s3", action="store_true",
                        help="only the loader on local disk against the local S3 server")
    parser.add_argument("--train-epoch", action="store_true",
                        help="also time one epoch of the tiny model on the train split (CPU)")
    parser.add_argument("--train-runs", type=int, default=3,
                        help="with --train-epoch: fresh-process epochs per kind of frames, "
                             "interleaved (default 3; the medians)")
    parser.add_argument("--previous", type=Path,
                        help="a git worktree of an earlier commit: time its loader against "
                             "this tree's on the same data, interleaved in fresh processes")
    parser.add_argument("--repeat", type=int, default=2,
                        help="with --previous: runs of each tree per loader (default 2)")
    args = parser.parse_args()
    root = args.keep or Path(tempfile.mkdtemp(prefix="paad-loader-bench-"))
    images = ("source", "raw") if args.image == "both" else (args.image,)
    try:
        datasets = {}
        for image in images:
            t0 = time.perf_counter()
            dataset = root / f"dataset-{image}"
            datasets[image] = dataset, write_dataset(dataset, args.samples, 4,
                                                     np.random.default_rng(0), image)
            size = sum(p.stat().st_size for p in (dataset / names.SHARDS_DIR).rglob("*")
                       if p.is_file())
            print(f"wrote {args.samples} samples ({image} frames) in "
                  f"{time.perf_counter() - t0:.1f} s: {size / args.samples / 1e3:,.1f} kB "
                  "per sample")
        dataset, split = datasets[images[0]]
        if args.s3:
            time_s3(dataset, split, root, args.workers, args.epochs)
            return
        table = write_reference_style(root / "reference", dataset, args.reference_samples)
        ref, ref_cpu = time_reference(table, args.workers)
        cores = os.cpu_count() or 1
        print(f"load average before timing: {os.getloadavg()[0]:.1f} on {cores} cores")
        print(f"reference-style loader, {args.workers} workers: {ref:,.0f} samples/s; "
              f"{ref_cpu * 1e3:.2f} CPU-ms per sample")
        if "source" in datasets:
            decode_s = time_decode(datasets["source"][0])
        if args.previous is not None:
            compare_trees(datasets, args.previous.resolve(), args)
            print(f"load average after: {os.getloadavg()[0]:.1f}")
            if "source" in datasets:
                print(f"the decode alone: {decode_s * 1e3:.3f} CPU-ms per sample")
            if args.train_epoch:
                compare_train_epochs(datasets, root, args.train_runs)
            return
        orders = ("uniform", "chunks") if args.order == "both" else (args.order,)
        for order in orders:
            for image in images:
                dataset, split = datasets[image]
                for spec in args.kinds.split(","):
                    kind, jitter = spec.split("+")[0], spec.endswith("+jitter")
                    rates, cpu = time_chunked(dataset, split, args.workers, args.epochs,
                                              jitter, kind, order)
                    text = ", ".join(f"{r:,.0f}" for r in rates)
                    what = "normalised + colour jitter" if jitter else "normalised"
                    print(f"{order} shuffle, {image} frames, {args.workers} worker {kind}, "
                          f"{what}: {text} samples/s per epoch ({rates[-1] / ref:.1f}x the "
                          f"reference style); {cpu * 1e3:.2f} CPU-ms per sample "
                          f"({ref_cpu / cpu:.1f}x less)")
        print(f"load average after: {os.getloadavg()[0]:.1f}")
        if args.train_epoch:
            compare_train_epochs(datasets, root, args.train_runs)
    finally:
        if args.keep is None:
            shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
