"""Simulator speed: ``paad_data.synth.synthesize`` of this tree against an older commit.

    python benchmarks/synth_bench.py [--previous REV] [--runs 3] [--days 7]
        [--recordings-per-day 1] [--minutes 2] [--format bag] [--seed 0] [--workers N]
        [--check-formats] [--work DIR]

The defaults are the recordings the demo writes (``paad_data.demo.DemoSettings``: 7 days of
one 2-minute ROS1 bag, seed 0), with ``synthesize``'s own choice of worker processes (one
per core). Each run writes them into a fresh folder from a fresh Python process, so its
wall time includes the imports and its CPU time (user + system) counts every process it
started. With ``--previous REV`` that commit is checked out in a temporary git worktree and
run from there (``PYTHONPATH``, the same interpreter and virtual environment) beside this
tree: interleaved, the order swapped every run, so load changes fall on both alike.

Every run's files are hashed (sha256 of each file, by path): the runs of one tree must
agree, and with ``--previous`` this tree's files must equal the previous commit's, byte for
byte. ``--check-formats`` adds, once per tree, short recordings (2 days of 30 s, seeds 1, 2
and 3) in every format the synth command offers, compared the same way.

Prints each run, the medians of wall and CPU time, the ratios previous / this, the load
average before and after, and whether the files are identical.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

FORMATS = ("bag", "ros2", "ros2-mcap", "mcap", "mcap-cdr")
CHECK_SEEDS = (1, 2, 3)

# Run in the child: synthesize as asked, then say which paad_data it imported.
_CHILD = """
import json, sys
from pathlib import Path
import paad_data.synth as synth
args = json.loads(sys.argv[1])
for job in args["jobs"]:
    synth.synthesize(Path(job.pop("out")), **job)
print(json.dumps({"module": synth.__file__}))
"""


def tree_hashes(folder: Path) -> dict[str, str]:
    """sha256 of every file under ``folder``, by path relative to it."""
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*")) if p.is_file()
    }


def _cpu_children() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


@dataclass(frozen=True)
class Run:
    wall_s: float
    cpu_s: float
    module: str  # the paad_data.synth the child imported
    hashes: dict[str, str]


def run_once(jobs: list[dict[str, object]], tree: Path | None) -> Run:
    """Run ``jobs`` (synthesize keyword arguments plus ``out``) in a fresh process, from
    ``tree`` (None: this tree); wall and CPU seconds, the module imported, the hashes."""
    env = dict(os.environ)
    if tree is not None:
        env["PYTHONPATH"] = str(tree)
    cwd = tree if tree is not None else Path(__file__).resolve().parent.parent
    cpu0 = _cpu_children()
    started = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", _CHILD, json.dumps({"jobs": jobs})],
                          check=True, capture_output=True, text=True, env=env, cwd=cwd)
    wall = time.perf_counter() - started
    cpu = _cpu_children() - cpu0
    module = json.loads(done.stdout.splitlines()[-1])["module"]
    hashes: dict[str, str] = {}
    for job in jobs:
        out = Path(str(job["out"]))
        hashes.update({f"{out.name}/{k}": v for k, v in tree_hashes(out).items()})
    return Run(wall, cpu, module, hashes)


def demo_jobs(out: Path, args: argparse.Namespace) -> list[dict[str, object]]:
    job: dict[str, object] = {
        "out": str(out / "demo"), "days": args.days,
        "recordings_per_day": args.recordings_per_day, "minutes": args.minutes,
        "fmt": args.format, "seed": args.seed,
    }
    if args.workers is not None:
        job["workers"] = args.workers
    return [job]


def format_jobs(out: Path) -> list[dict[str, object]]:
    return [
        {"out": str(out / f"{fmt}-seed{seed}"), "days": 2, "recordings_per_day": 1,
         "minutes": 0.5, "fmt": fmt, "seed": seed}
        for fmt in FORMATS for seed in CHECK_SEEDS
    ]


def compare(name: str, a: dict[str, str], b: dict[str, str]) -> bool:
    """Print whether two hash maps agree; True when they do."""
    if a == b:
        print(f"{name}: identical ({len(a)} files)")
        return True
    differ = sorted(k for k in a.keys() | b.keys() if a.get(k) != b.get(k))
    print(f"{name}: DIFFERENT in {len(differ)} of {len(a.keys() | b.keys())} files, e.g. "
          + ", ".join(differ[:5]))
    return False


def _load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"{one:.2f}, {five:.2f}, {fifteen:.2f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--previous", help="also time the simulator of this commit")
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--days", type=int, default=7)
    parser.add_argument("--recordings-per-day", type=int, default=1)
    parser.add_argument("--minutes", type=float, default=2.0)
    parser.add_argument("--format", default="bag", choices=FORMATS)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, help="synthesize's workers (default: its own)")
    parser.add_argument("--check-formats", action="store_true",
                        help="also compare short recordings in every format, seeds 1-3")
    parser.add_argument("--work", type=Path, help="folder for the outputs (default: a temp)")
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="synth-bench-", dir=args.work))
    here = Path(__file__).resolve().parent.parent
    trees: dict[str, Path | None] = {"this": None}
    if args.previous:
        rev = subprocess.run(["git", "rev-parse", "--short", args.previous], check=True,
                             capture_output=True, text=True, cwd=here).stdout.strip()
        previous = work / f"tree-{rev}"
        subprocess.run(["git", "worktree", "add", "--detach", str(previous), args.previous],
                       check=True, capture_output=True, cwd=here)
        trees[f"previous ({rev})"] = previous
    names = list(trees)
    print(f"load average at the start: {_load()} ({os.cpu_count()} CPUs)")
    print(f"synthesize: {args.days} day(s) x {args.recordings_per_day} x {args.minutes:g} min, "
          f"{args.format}, seed {args.seed}, workers "
          f"{args.workers if args.workers is not None else 'default'}")
    results: dict[str, list[Run]] = {name: [] for name in names}
    ok = True
    try:
        for i in range(args.runs):
            order = names if i % 2 == 0 else names[::-1]
            for name in order:
                out = work / f"run{i}-{name.split()[0]}"
                r = run_once(demo_jobs(out, args), trees[name])
                shutil.rmtree(out, ignore_errors=True)
                results[name].append(r)
                print(f"run {i + 1} {name:20s} wall {r.wall_s:7.2f} s  CPU {r.cpu_s:7.2f} s  "
                      f"(load {_load()}; {r.module})", flush=True)
        checks: dict[str, dict[str, str]] = {}
        if args.check_formats:
            for name in names:
                out = work / f"formats-{name.split()[0]}"
                r = run_once(format_jobs(out), trees[name])
                shutil.rmtree(out, ignore_errors=True)
                checks[name] = r.hashes
                print(f"formats {name:20s} wall {r.wall_s:7.2f} s  CPU {r.cpu_s:7.2f} s",
                      flush=True)
    finally:
        if args.previous:
            subprocess.run(["git", "worktree", "remove", "--force", str(trees[names[-1]])],
                           check=False, capture_output=True, cwd=here)
        shutil.rmtree(work, ignore_errors=True)
    print(f"load average at the end: {_load()}")
    med = {}
    for name in names:
        walls = [r.wall_s for r in results[name]]
        cpus = [r.cpu_s for r in results[name]]
        med[name] = (statistics.median(walls), statistics.median(cpus))
        print(f"{name:20s} median wall {med[name][0]:7.2f} s, CPU {med[name][1]:7.2f} s  "
              f"(walls {', '.join(f'{w:.1f}' for w in walls)}; "
              f"CPUs {', '.join(f'{c:.1f}' for c in cpus)})")
    for name in names:
        first = results[name][0].hashes
        for j, r in enumerate(results[name][1:], start=2):
            ok &= compare(f"{name}: run {j} against run 1", first, r.hashes)
    if len(names) > 1:
        this, prev = names
        ok &= compare(f"this against {prev}", results[this][0].hashes,
                      results[prev][0].hashes)
        if checks:
            ok &= compare(f"every format, seeds {CHECK_SEEDS}: this against {prev}",
                          checks[this], checks[prev])
        print(f"speed-up (previous / this): wall {med[prev][0] / med[this][0]:.2f}x, "
              f"CPU {med[prev][1] / med[this][1]:.2f}x")
    if not ok:
        sys.exit(1)


if __name__ == "__main__":
    main()
