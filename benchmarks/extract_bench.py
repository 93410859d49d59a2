"""Extraction speed: paad-data extract against a naive extractor and against the floor.

    python benchmarks/extract_bench.py [--recording BAG] [--runs 3] [--work DIR]

Without --recording, a 10-minute synthetic ROS1 bag (30 Hz camera) is written with
paad_data.synth into --work (default /tmp/bench, kept for later runs). Each method runs
--runs times, each time in a fresh process (so peak RSS and CPU time are its own), single
worker:

  a  naive: decode every message and every camera frame, keep the latest of each stream,
     sample the 3 Hz ticks, write the arrays with zarr at the end;
  b  floor: a plain scan of the file's messages (no deserialising), keeping as many
     JPEGs as c keeps samples, and writing their source bytes and the other output arrays
     with np.save (``--floor decode``: decoding the JPEGs and saving the pixels instead, the
     floor of raw-image datasets);
  c  paad-data extract (with its helper process, whose CPU time counts in c's);
  p  with ``--previous REV``: paad-data extract of that commit, checked out in a temporary
     git worktree (``output.image`` does not exist there: raw images).

Prints the medians, the ratios a/c, c/b and p/c, each method's peak RSS (for c, also its
helper process's), and the size of c's (and p's) shards: bytes per sample, and against the
stored frames' bytes plus the other arrays.
"""

from __future__ import annotations

import argparse
import json
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

S = 1_000_000_000


def synth_recording(work: Path) -> Path:
    from paad_data.synth import synthesize

    folder = work / "synth-10min-bag"
    found = sorted(folder.glob("*.bag")) if folder.is_dir() else []
    if found:
        return found[0]
    return synthesize(folder, days=1, recordings_per_day=1, minutes=10, fmt="bag", seed=7)[0]


def run_naive(bag: Path, out: Path) -> int:
    import cv2
    import zarr

    from paad_data.config import ExtractConfig
    from paad_data.recording import open_recording
    from paad_data.render.projection import render_path_image
    from paad_data.sample.decode import field_value, lidar_ranges, plan_points

    cfg = ExtractConfig()
    t = cfg.topics
    roles = {t.camera.topic: "camera", t.lidar.topic: "lidar", t.plan.topic: "plan",
             t.mode.topic: "mode"}
    latest: dict[str, tuple[int, object]] = {}
    rows: dict[str, list[np.ndarray]] = {k: [] for k in ("image", "path_image", "path_xy",
                                                           "lidar", "stamp_ns")}
    next_tick = None
    with open_recording(bag) as rec:
        for m in rec.messages(list(roles)):
            role = roles[m.topic]
            if role == "camera":
                bgr = cv2.imdecode(np.frombuffer(m.msg.data, np.uint8), cv2.IMREAD_COLOR)
                value: object = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
            elif role == "lidar":
                value = lidar_ranges(m.msg, 1081, False)[0]
            elif role == "plan":
                value = plan_points(m.msg, 9)
            else:
                value = int(field_value(m.msg, "drive_mode", m.topic)) == 2
            latest[role] = (m.log_time_ns, value)
            if len(latest) < 4:
                continue
            if next_tick is None:
                next_tick = m.log_time_ns
            while next_tick <= m.log_time_ns:
                if latest["mode"][1] and all(v[1] is not None for v in latest.values()):
                    xy = latest["plan"][1]
                    rows["image"].append(latest["camera"][1])  # type: ignore[arg-type]
                    rows["path_image"].append(render_path_image(xy))  # type: ignore[arg-type]
                    rows["path_xy"].append(xy)  # type: ignore[arg-type]
                    rows["lidar"].append(latest["lidar"][1])  # type: ignore[arg-type]
                    rows["stamp_ns"].append(np.int64(next_tick))
                next_tick += S // 3
    group = zarr.open_group(str(out), mode="w")
    for name, values in rows.items():
        data = np.stack(values)
        group.create_array(name, data=data, chunks=(32, *data.shape[1:]))
    return len(rows["stamp_ns"])


def _jpeg_of_raw_compressed_image(raw: memoryview) -> memoryview:
    """The data field of a ROS1 CompressedImage's bytes (header, format, data)."""
    off = 12  # seq, stamp
    off += 4 + int.from_bytes(raw[off : off + 4], "little")  # frame_id
    off += 4 + int.from_bytes(raw[off : off + 4], "little")  # format
    n = int.from_bytes(raw[off : off + 4], "little")
    return raw[off + 4 : off + 4 + n]


def run_floor(bag: Path, out: Path, n_samples: int, decode: bool = False) -> int:
    import cv2
    from rosbags.rosbag1 import Reader

    frames = []
    n_camera = 0
    with Reader(bag) as reader:
        for conn, _, raw in reader.messages():
            if conn.msgtype.endswith("CompressedImage"):
                if n_camera % 10 == 0 and len(frames) < n_samples:
                    frames.append(bytes(_jpeg_of_raw_compressed_image(memoryview(raw))))
                n_camera += 1
    out.mkdir(parents=True)
    n = len(frames)
    if decode:
        images = np.zeros((len(frames), 240, 320, 3), np.uint8)
        for i, jpeg in enumerate(frames):
            bgr = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
            images[i] = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    else:  # the source bytes, one after another, and their lengths
        images = np.frombuffer(b"".join(frames), np.uint8)
        np.save(out / "image_lengths.npy", np.array([len(f) for f in frames], np.int64))
    arrays = {"image": images, "path_image": np.zeros((n, 128, 320), np.uint8),
              "path_xy": np.zeros((n, 9, 2), np.float32), "lidar": np.zeros((n, 1081), np.float32),
              "label": np.zeros((n, 10), np.uint8), "stamp_ns": np.zeros(n, np.int64)}
    for name, data in arrays.items():
        np.save(out / f"{name}.npy", data)
    return n


def _old_layout() -> bool:
    import importlib.util

    spec = importlib.util.find_spec("paad_data.dataset")
    return spec is not None and spec.submodule_search_locations is not None


def run_extract(bag: Path, out: Path) -> int:
    # A checkout from before the staged layout (--previous) has a package paad_data.dataset
    # (now a module, the Python API's); looking for it first keeps an editable install of
    # this one from filling in its modules.
    if _old_layout():
        from paad_data.dataset.extract import extract  # type: ignore[import-not-found]
    else:
        from paad_data.extraction.run import extract

    (result,) = extract([bag], out, workers=1)
    return result.n_samples


def shard_sizes(dataset: Path) -> dict[str, float]:
    """Bytes of the shards, of their image arrays, and of the stored frames themselves."""
    shards = dataset / "shards"
    files = [p for p in shards.rglob("*") if p.is_file()]
    image = [p for p in files if p.relative_to(shards).parts[1:2] == ("image",)]
    total = sum(p.stat().st_size for p in files)
    image_bytes = sum(p.stat().st_size for p in image)
    frames = 0
    import zarr

    from paad_data.store.layout import quiet_vlen_warning

    quiet_vlen_warning()
    for shard in shards.glob("*.zarr"):
        arr = zarr.open_group(str(shard), mode="r")["image"]
        if arr.dtype == object:
            frames += sum(len(b) for b in arr[:])
        else:
            frames += int(np.prod(arr.shape))
    return {"shard_bytes": total, "image_bytes": image_bytes, "frame_bytes": frames}


def run_previous(bag: Path, out: Path, tree: Path) -> int:
    # A commit from before the staged layout has paad_data.dataset.extract instead.
    code = ("import sys, importlib.util; from pathlib import Path\n"
            "spec = importlib.util.find_spec('paad_data.dataset')\n"
            "if spec is not None and spec.submodule_search_locations is not None:\n"
            "    from paad_data.dataset.extract import extract\n"
            "else:\n"
            "    from paad_data.extraction.run import extract\n"
            "(r,) = extract([Path(sys.argv[1])], Path(sys.argv[2]), workers=1)\n"
            "print(r.n_samples)")
    env = {**__import__("os").environ, "PYTHONPATH": str(tree)}
    done = subprocess.run([sys.executable, "-c", code, str(bag), str(out)], check=True,
                          capture_output=True, text=True, env=env, cwd=tree)
    return int(done.stdout.split()[-1])


def one(method: str, bag: Path, n_samples: int, floor: str = "source",
        tree: Path | None = None) -> None:
    out = Path(tempfile.mkdtemp(prefix=f"bench-{method}-"))
    shutil.rmtree(out)
    started = time.perf_counter()
    if method == "a":
        n = run_naive(bag, out)
    elif method == "b":
        n = run_floor(bag, out, n_samples, decode=floor == "decode")
    elif method == "p":
        assert tree is not None
        n = run_previous(bag, out, tree)
    else:
        n = run_extract(bag, out)
    seconds = time.perf_counter() - started
    sizes = shard_sizes(out) if method in ("c", "p") else {}
    shutil.rmtree(out, ignore_errors=True)
    usage = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)  # the sample process
    cpu_s = usage.ru_utime + usage.ru_stime + children.ru_utime + children.ru_stime
    print(json.dumps({"method": method, "seconds": seconds, "samples": n,
                      "rss_mb": usage.ru_maxrss / 1024, "cpu_s": cpu_s,
                      "child_rss_mb": children.ru_maxrss / 1024, **sizes}))


def measure(method: str, bag: Path, n_samples: int, floor: str = "source",
            tree: Path | None = None) -> dict[str, float]:
    cmd = [sys.executable, __file__, "--one", method, "--recording", str(bag),
           "--samples", str(n_samples), "--floor", floor]
    if tree is not None:
        cmd += ["--tree", str(tree)]
    line = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout.splitlines()[-1]
    result: dict[str, float] = json.loads(line)
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recording", type=Path)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--work", type=Path, default=Path("/tmp/bench"))
    parser.add_argument("--one", choices=["a", "b", "c", "p"])
    parser.add_argument("--samples", type=int, default=0)
    parser.add_argument("--floor", choices=["source", "decode"], default="source")
    parser.add_argument("--methods", default="a,b,c", help="which of a, b, c to run")
    parser.add_argument("--previous", help="also time paad-data extract of this commit (p)")
    parser.add_argument("--tree", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        one(args.one, args.recording, args.samples, args.floor, args.tree)
        return
    args.work.mkdir(parents=True, exist_ok=True)
    bag = args.recording or synth_recording(args.work)
    print(f"recording: {bag} ({bag.stat().st_size / 1e6:.0f} MB)")
    methods = [m for m in args.methods.split(",") if m]
    tree = None
    if args.previous:
        tree = Path(tempfile.mkdtemp(prefix="bench-previous-"))
        subprocess.run(["git", "worktree", "add", "--detach", str(tree), args.previous],
                       check=True, capture_output=True, cwd=Path(__file__).parent)
        methods.append("p")
    results: dict[str, list[dict[str, float]]] = {m: [] for m in methods}
    try:
        for _ in range(args.runs):
            c = measure("c", bag, 0)
            if "c" in results:
                results["c"].append(c)
            if "b" in results:
                results["b"].append(measure("b", bag, int(c["samples"]), args.floor))
            if "a" in results:
                results["a"].append(measure("a", bag, 0))
            if "p" in results:
                results["p"].append(measure("p", bag, 0, tree=tree))
    finally:
        if tree is not None:
            subprocess.run(["git", "worktree", "remove", "--force", str(tree)], check=False,
                           cwd=Path(__file__).parent)
    med = {k: statistics.median(r["seconds"] for r in v) for k, v in results.items()}
    names = {"a": "naive", "b": f"floor ({args.floor})", "c": "paad-data extract",
             "p": f"extract at {args.previous}"}
    for k in methods:
        rss = max(r["rss_mb"] for r in results[k])
        child = max(r.get("child_rss_mb", 0.0) for r in results[k])
        runs = ", ".join(f"{r['seconds']:.2f}" for r in results[k])
        cpu = statistics.median(r["cpu_s"] for r in results[k])
        print(f"{k} {names[k]:18s} median {med[k]:6.2f} s  (runs {runs}; CPU {cpu:.2f} s; "
              f"{int(results[k][0]['samples'])} samples; peak RSS {rss:.0f} MB"
              + (f", its helper process {child:.0f} MB)" if k == "c" and child else ")"))
    if "a" in med and "c" in med:
        print(f"a / c = {med['a'] / med['c']:.2f} (target >= 5)")
    if "b" in med and "c" in med:
        print(f"c / b = {med['c'] / med['b']:.2f} (target <= 1.5 with the source floor)")
    if "p" in med and "c" in med:
        print(f"p / c = {med['p'] / med['c']:.2f} (target > 1: faster than the previous code)")
    for k in ("c", "p"):
        if k in results and results[k] and "shard_bytes" in results[k][0]:
            r = results[k][0]
            n = int(r["samples"])
            other = r["shard_bytes"] - r["image_bytes"]
            print(f"{k} shards: {r['shard_bytes'] / 1e6:.1f} MB, {r['shard_bytes'] / n:,.0f} "
                  f"bytes per sample (image {r['image_bytes'] / n:,.0f}, stored frames "
                  f"{r['frame_bytes'] / n:,.0f}, other arrays {other / n:,.0f}); shards / "
                  f"(stored frames + other arrays) = "
                  f"{r['shard_bytes'] / (r['frame_bytes'] + other):.3f} (target <= 1.15)")


if __name__ == "__main__":
    main()
