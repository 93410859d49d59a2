"""How extraction checks that a frame decodes: the full decode against cheaper checks.

    python benchmarks/frame_bench.py [--recording BAG] [--frames 300] [--damaged 40]

Takes every 10th camera frame of the recording (default: the 10-minute synthetic bag of
extract_bench.py, /tmp/bench/synth-10min-bag), times per frame (one thread, CPU time,
median of 3): ``cv2.imdecode`` (IMREAD_COLOR), the same plus BGR to RGB, and
``IMREAD_REDUCED_COLOR_8`` / ``IMREAD_REDUCED_GRAYSCALE_8`` (1/8 scale). Then damages
``--damaged`` frames many ways (truncated at many points, single bytes changed, 64-byte
runs overwritten) and counts where the reduced decode and the full decode disagree about
whether the frame decodes.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import cv2
import numpy as np

from paad_data.config import ExtractConfig
from paad_data.recording import open_recording


def frames_of(recording: Path, n: int) -> list[bytes]:
    topic = ExtractConfig().topics.camera.topic
    out: list[bytes] = []
    with open_recording(recording) as rec:
        for i, message in enumerate(rec.messages([topic])):
            if i % 10 == 0:
                out.append(bytes(message.msg.data))
            if len(out) >= n:
                break
    return out


def decodes(data: bytes, flag: int) -> bool:
    buf = np.frombuffer(data, np.uint8)
    return bool(buf.size) and cv2.imdecode(buf, flag) is not None


def damaged(frames: list[bytes], rng: np.random.Generator) -> list[bytes]:
    cases = []
    for data in frames:
        n = len(data)
        cases += [data[:cut] for cut in (*range(0, 700, 7), *rng.integers(700, n, 40))]
        for _ in range(60):
            copy = bytearray(data)
            copy[int(rng.integers(0, n))] = int(rng.integers(0, 256))
            cases.append(bytes(copy))
        for _ in range(20):
            copy = bytearray(data)
            at = int(rng.integers(0, n - 64))
            copy[at : at + 64] = rng.integers(0, 256, 64, dtype=np.uint8).tobytes()
            cases.append(bytes(copy))
    return cases


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recording", type=Path,
                        default=Path("/tmp/bench/synth-10min-bag/2021-06-01-09-00-00.bag"))
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--damaged", type=int, default=40)
    args = parser.parse_args()
    recording = args.recording
    if recording.is_dir() or not recording.exists():
        recording = sorted(recording.parent.glob("*.bag"))[0]
    cv2.setNumThreads(1)
    frames = frames_of(recording, args.frames)
    print(f"{len(frames)} frames of {recording}, {np.mean([len(f) for f in frames]):,.0f} "
          "bytes on average")
    ways = {
        "full decode (IMREAD_COLOR)": lambda b: cv2.imdecode(np.frombuffer(b, np.uint8),
                                                             cv2.IMREAD_COLOR),
        "full decode + BGR to RGB": lambda b: cv2.cvtColor(
            cv2.imdecode(np.frombuffer(b, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB),
        "IMREAD_REDUCED_COLOR_8": lambda b: cv2.imdecode(np.frombuffer(b, np.uint8),
                                                         cv2.IMREAD_REDUCED_COLOR_8),
        "IMREAD_REDUCED_GRAYSCALE_8": lambda b: cv2.imdecode(np.frombuffer(b, np.uint8),
                                                             cv2.IMREAD_REDUCED_GRAYSCALE_8),
    }
    for name, way in ways.items():
        times = []
        for _ in range(3):
            started = time.process_time()
            for data in frames:
                way(data)
            times.append((time.process_time() - started) / len(frames))
        print(f"{name:28s} {sorted(times)[1] * 1e3:.3f} CPU-ms per frame (median of 3)")
    cases = damaged(frames[: args.damaged], np.random.default_rng(0))
    refused = disagree = 0
    for data in cases:
        full = decodes(data, cv2.IMREAD_COLOR)
        refused += not full
        disagree += full != decodes(data, cv2.IMREAD_REDUCED_COLOR_8)
    print(f"{len(cases)} damaged frames: the full decode refuses {refused}; the 1/8-scale "
          f"decode disagrees with it on {disagree}")


if __name__ == "__main__":
    main()
