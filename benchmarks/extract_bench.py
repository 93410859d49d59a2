"""Extraction speed: paad-data extract against a naive extractor and against the floor.

    python benchmarks/extract_bench.py [--recording BAG] [--runs 3] [--work DIR]

Without --recording, a 10-minute synthetic ROS1 bag (30 Hz camera) is written with
paad_data.synth into --work (default /tmp/bench, kept for later runs). Each method runs
--runs times, each time in a fresh process (so peak RSS and CPU time are its own), single
worker:

  a  naive: decode every message and every camera frame, keep the latest of each stream,
     sample the 3 Hz ticks, write the arrays with zarr at the end;
  b  floor: a plain scan of the file's messages (no deserialising), decoding as many
     JPEGs as c keeps samples, and writing the output arrays' bytes with np.save;
  c  paad-data extract (with its helper process, whose CPU time counts in c's);
  p  with --baseline DIR: the same, by the paad-data checkout in DIR (e.g. the previous
     commit in a git worktree, with links paad_data/cli -> ../cli and paad_data/schemas ->
     ../schemas), run in turn with c so both see the same load.

Prints the medians, the ratios a/c and c/b, and each method's peak RSS (for c, also its
helper process's).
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


def run_floor(bag: Path, out: Path, n_samples: int) -> int:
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
    images = np.zeros((len(frames), 240, 320, 3), np.uint8)
    for i, jpeg in enumerate(frames):
        bgr = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
        images[i] = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    out.mkdir(parents=True)
    n = len(frames)
    arrays = {"image": images, "path_image": np.zeros((n, 128, 320), np.uint8),
              "path_xy": np.zeros((n, 9, 2), np.float32), "lidar": np.zeros((n, 1081), np.float32),
              "label": np.zeros((n, 10), np.uint8), "stamp_ns": np.zeros(n, np.int64)}
    for name, data in arrays.items():
        np.save(out / f"{name}.npy", data)
    return n


def run_extract(bag: Path, out: Path) -> int:
    import importlib.util

    # A checkout from before the staged layout (--baseline) has paad_data.dataset; looking
    # for it first keeps an editable install of this one from filling in its modules.
    if importlib.util.find_spec("paad_data.dataset") is not None:
        from paad_data.dataset.extract import extract  # type: ignore[import-not-found]
    else:
        from paad_data.extract.run import extract

    (result,) = extract([bag], out, workers=1)
    return result.n_samples


def one(method: str, bag: Path, n_samples: int) -> None:
    out = Path(tempfile.mkdtemp(prefix=f"bench-{method}-"))
    shutil.rmtree(out)
    started = time.perf_counter()
    if method == "a":
        n = run_naive(bag, out)
    elif method == "b":
        n = run_floor(bag, out, n_samples)
    else:
        n = run_extract(bag, out)
    seconds = time.perf_counter() - started
    shutil.rmtree(out, ignore_errors=True)
    usage = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)  # the sample process
    cpu_s = usage.ru_utime + usage.ru_stime + children.ru_utime + children.ru_stime
    print(json.dumps({"method": method, "seconds": seconds, "samples": n,
                      "rss_mb": usage.ru_maxrss / 1024, "cpu_s": cpu_s,
                      "child_rss_mb": children.ru_maxrss / 1024}))


def measure(method: str, bag: Path, n_samples: int, baseline: Path | None = None
            ) -> dict[str, float]:
    import os

    cmd = [sys.executable, __file__, "--one", "c" if method == "p" else method,
           "--recording", str(bag), "--samples", str(n_samples)]
    env = dict(os.environ)
    if method == "p":
        assert baseline is not None
        env["PYTHONPATH"] = str(baseline.resolve())
    line = subprocess.run(cmd, check=True, capture_output=True, text=True,
                          env=env).stdout.splitlines()[-1]
    result: dict[str, float] = json.loads(line)
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recording", type=Path)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--work", type=Path, default=Path("/tmp/bench"))
    parser.add_argument("--one", choices=["a", "b", "c"])
    parser.add_argument("--samples", type=int, default=0)
    parser.add_argument("--baseline", type=Path, help="another paad-data checkout: method p")
    args = parser.parse_args()
    if args.one:
        one(args.one, args.recording, args.samples)
        return
    args.work.mkdir(parents=True, exist_ok=True)
    bag = args.recording or synth_recording(args.work)
    print(f"recording: {bag} ({bag.stat().st_size / 1e6:.0f} MB)")
    results: dict[str, list[dict[str, float]]] = {"a": [], "b": [], "c": []}
    if args.baseline is not None:
        results["p"] = []
    for _ in range(args.runs):
        c = measure("c", bag, 0)
        results["c"].append(c)
        if args.baseline is not None:
            results["p"].append(measure("p", bag, 0, args.baseline))
        results["b"].append(measure("b", bag, int(c["samples"])))
        results["a"].append(measure("a", bag, 0))
    med = {k: statistics.median(r["seconds"] for r in v) for k, v in results.items()}
    names = {"a": "naive", "b": "floor", "c": "paad-data extract", "p": "baseline checkout"}
    for k, runs_k in results.items():
        rss = max(r["rss_mb"] for r in runs_k)
        child = max(r.get("child_rss_mb", 0.0) for r in runs_k)
        runs = ", ".join(f"{r['seconds']:.2f}" for r in runs_k)
        cpu = statistics.median(r["cpu_s"] for r in runs_k)
        print(f"{k} {names[k]:18s} median {med[k]:6.2f} s  (runs {runs}; CPU {cpu:.2f} s; "
              f"{int(runs_k[0]['samples'])} samples; peak RSS {rss:.0f} MB"
              + (f", its helper process {child:.0f} MB)" if k == "c" and child else ")"))
    print(f"a / c = {med['a'] / med['c']:.2f} (target >= 5)")
    print(f"c / b = {med['c'] / med['b']:.2f} (target <= 2)")
    if "p" in med:
        print(f"c / p = {med['c'] / med['p']:.2f} (this checkout against {args.baseline})")


if __name__ == "__main__":
    main()
