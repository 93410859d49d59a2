"""Mutated small recordings through inspect and extract: only PaadError may escape.

The base recordings (a ROS1 bag and a ROS2 MCAP, the four TerraSentia topics, 10 s) are
written once; each example flips, cuts, inserts, overwrites or repeats bytes of one.
PAAD_FAULT_FUZZ_EXAMPLES sets the number of examples (default 500).
"""

from __future__ import annotations

import itertools
import os
import shutil
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from paad_data.config import ExtractConfig
from paad_data.errors import PaadError
from paad_data.extraction.inspect import inspect_recording
from paad_data.extraction.run import extract
from tests.faults.corpus import tiny_bag, tiny_mcap

EXAMPLES = int(os.environ.get("PAAD_FAULT_FUZZ_EXAMPLES", "500"))


class Originals(dict[str, bytes]):
    def __repr__(self) -> str:  # keeps hypothesis' report of a failing case short
        return f"<base recordings: {', '.join(f'{k} {len(v)} bytes' for k, v in self.items())}>"


@pytest.fixture(scope="module")
def originals(tmp_path_factory: pytest.TempPathFactory) -> Originals:
    root = tmp_path_factory.mktemp("fuzz-originals")
    return Originals(bag=tiny_bag(root / "tiny.bag").read_bytes(),
                     mcap=tiny_mcap(root / "tiny.mcap").read_bytes())


# Where an operation applies: a fraction of the file, or a byte offset from its start or end
# (the headers, and the index or summary at the end, are where damage does most).
where = st.one_of(
    st.tuples(st.just("frac"), st.floats(0.0, 1.0)),
    st.tuples(st.just("start"), st.integers(0, 600)),
    st.tuples(st.just("end"), st.integers(1, 3000)),
)
operation = st.tuples(
    st.sampled_from(["flip", "cut", "insert", "overwrite", "repeat", "zero"]),
    where, st.binary(min_size=1, max_size=16), st.integers(1, 4096),
)


def _position(buf: bytearray, spot: tuple[str, float]) -> int:
    kind, value = spot
    n = len(buf)
    if kind == "frac":
        pos = int(float(value) * n)
    elif kind == "start":
        pos = int(value)
    else:
        pos = n - int(value)
    return min(max(pos, 0), max(n - 1, 0))


def mutate(data: bytes, ops: list[tuple[str, tuple[str, float], bytes, int]]) -> bytes:
    buf = bytearray(data)
    for kind, spot, junk, size in ops:
        pos = _position(buf, spot)
        if kind == "flip" and buf:
            buf[pos] ^= junk[0] or 0xFF
        elif kind == "cut":
            del buf[pos:]
        elif kind == "insert":
            buf[pos:pos] = junk
        elif kind == "overwrite":
            buf[pos : pos + len(junk)] = junk
        elif kind == "repeat":
            buf[pos:pos] = buf[max(pos - size, 0) : pos]
        else:
            buf[pos : pos + size] = bytes(len(buf[pos : pos + size]))
    return bytes(buf)


def _expected(err: PaadError, path: Path) -> None:
    text = str(err)
    assert text and "\n" not in text, text
    assert path.name in text, text


def test_mutation_helper_changes_bytes() -> None:
    data = bytes(range(256)) * 4
    assert mutate(data, [("cut", ("frac", 0.5), b"x", 1)]) == data[:512]
    assert mutate(data, [("flip", ("start", 3), b"\x01", 1)])[3] == 2
    assert mutate(data, [("zero", ("end", 10), b"x", 4)])[-10:-6] == bytes(4)
    assert len(mutate(data, [("repeat", ("start", 100), b"x", 30)])) == len(data) + 30


_counter = itertools.count()


@settings(max_examples=EXAMPLES, deadline=None, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(layout=st.sampled_from(["bag", "mcap"]),
       ops=st.lists(operation, min_size=1, max_size=4))
def test_mutated_recordings_give_paad_errors_only(
    originals: Originals, tmp_path: Path, layout: str,
    ops: list[tuple[str, tuple[str, float], bytes, int]],
) -> None:
    case = tmp_path / f"case{next(_counter)}"
    case.mkdir()
    path = case / f"fuzz.{layout}"
    path.write_bytes(mutate(originals[layout], ops))
    config = ExtractConfig()
    try:
        report = inspect_recording(path, config)
    except PaadError as err:
        event(f"inspect: {type(err).__name__}")
        _expected(err, path)
    else:
        event("inspect: ok")
        assert report["messages"] >= 0
        if not report["extract"]["ok"]:
            assert report["extract"]["error"]
    try:
        results = extract([path], case / "ds", config, workers=1)
    except PaadError as err:
        event(f"extract: {type(err).__name__}")
        _expected(err, path)
    else:
        event("extract: ok")
        assert results[0].n_samples > 0
    shutil.rmtree(case, ignore_errors=True)
