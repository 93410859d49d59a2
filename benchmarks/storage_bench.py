"""Recordings and datasets on object storage against the local disk, on a local S3 server
(moto, 127.0.0.1): extraction, reading a recording by ranged requests or staged, and what
``inspect`` of a remote recording reads.

    python benchmarks/storage_bench.py [--recording BAG] [--mcap MCAP] [--work DIR]

Without --recording, the 10-minute synthetic bag of extract_bench.py is written into
--work (default /tmp/bench, kept); --mcap, if given, is timed for ranged reads as well.
Each figure is one run: the whole ``paad-data extract`` command in a fresh process
(Python start-up included), local -> local, then s3:// -> s3://; then one full pass over
the raw messages, ranged from the store against staged (download, then read locally).
"""

from __future__ import annotations

import argparse
import functools
import os
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "tests" / "storage"))

import moto_server  # noqa: E402 - the tests' local S3 server

print = functools.partial(print, flush=True)  # progress as it comes


def s3_env(endpoint: str) -> dict[str, str]:
    return {"AWS_ENDPOINT_URL": endpoint, "AWS_ACCESS_KEY_ID": "bench",
            "AWS_SECRET_ACCESS_KEY": "bench-secret", "AWS_DEFAULT_REGION": "us-east-1"}


def timed_command(args: list[str], env: dict[str, str]) -> float:
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "paad_data", *args], env=env, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - start


def full_pass(rec: object) -> int:
    """Every raw message of every topic, as extraction reads them."""
    with rec as opened:  # type: ignore[attr-defined]
        topics = list(opened.info.topics)
        return sum(1 for _ in opened.raw_messages(topics))


def extract_both(bag: Path, bucket: str, tmp: str, env: dict[str, str]) -> None:
    local = timed_command(["extract", str(bag), "-o", f"{tmp}/ds", "--workers", "1"], env)
    remote = timed_command(["extract", f"s3://{bucket}/recs/{bag.name}", "-o",
                            f"s3://{bucket}/ds", "--workers", "1"], env)
    print(f"extract {bag.name} ({bag.stat().st_size / 1e6:,.0f} MB): local -> local "
          f"{local:.1f} s, s3:// -> s3:// {remote:.1f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recording", type=Path)
    parser.add_argument("--mcap", type=Path)
    parser.add_argument("--work", type=Path, default=Path("/tmp/bench"))
    parser.add_argument("--full-pass", choices=("all", "mcap", "none"), default="all",
                        help="which recordings get the full ranged and staged passes")
    parser.add_argument("--no-extract", action="store_true", help="skip the extractions")
    args = parser.parse_args()
    from extract_bench import synth_recording

    bag = args.recording or synth_recording(args.work)
    server = moto_server.start()
    os.environ.update(s3_env(server.endpoint))
    env = {**os.environ}
    try:
        import s3fs

        from paad_data.recording import open_recording
        from paad_data.recording.remote import ranged, stage

        fs = s3fs.S3FileSystem(skip_instance_cache=True)
        bucket = f"bench-{uuid.uuid4().hex[:8]}"
        fs.mkdir(bucket)
        start = time.perf_counter()
        recordings = [p for p in (bag, args.mcap) if p is not None]
        if args.no_extract and args.mcap is not None and args.recording is None:
            recordings = [args.mcap]  # the bag's figures come from a run with extraction
        for path in recordings:
            fs.put_file(str(path), f"{bucket}/recs/{path.name}")
        print(f"upload to the S3 server of {', '.join(p.name for p in recordings)}: "
              f"{time.perf_counter() - start:.1f} s")
        print(f"load average before: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
        with tempfile.TemporaryDirectory(prefix="paad-storage-bench-") as tmp:
            if not args.no_extract:
                extract_both(bag, bucket, tmp, env)
            for path in recordings:
                url = f"s3://{bucket}/recs/{path.name}"
                start = time.perf_counter()
                opened = ranged(url)
                assert opened is not None
                rec, remote_file = opened
                with rec as r:
                    n_topics = len(r.info.topics)
                index_s = time.perf_counter() - start
                print(f"{path.name}: index by ranged reads: {remote_file.bytes_read:,} of "
                      f"{path.stat().st_size:,} bytes "
                      f"({remote_file.bytes_read / path.stat().st_size:.2%}) in "
                      f"{remote_file.requests} requests, {index_s:.2f} s ({n_topics} topics)")
                if args.full_pass == "none" or (args.full_pass == "mcap"
                                                and path.suffix != ".mcap"):
                    continue
                start = time.perf_counter()
                opened = ranged(url)
                assert opened is not None
                n = full_pass(opened[0])
                ranged_s = time.perf_counter() - start
                start = time.perf_counter()
                staged, _ = stage(url, Path(tmp))
                download_s = time.perf_counter() - start
                n_local = full_pass(open_recording(staged))
                staged_s = time.perf_counter() - start
                staged.unlink()
                print(f"{path.name}: every raw message ({n:,}): ranged {ranged_s:.1f} s "
                      f"({opened[1].requests} requests); staged {staged_s:.1f} s "
                      f"(download {download_s:.1f} s, then local reads); "
                      f"same count: {n == n_local}")
        print(f"load average after: {os.getloadavg()[0]:.1f}")
    finally:
        server.stop()


if __name__ == "__main__":
    main()
