"""Mutated recordings (flipped, cut, inserted bytes): only PaadError ever escapes."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from paad_data.errors import PaadError
from paad_data.recording import open_recording
from tests.recording import writers as w

_ORIGINALS: dict[str, bytes] = {}
# About 100 cases in all by default; raise with PAAD_FUZZ_EXAMPLES for a longer run.
EXAMPLES = int(os.environ.get("PAAD_FUZZ_EXAMPLES", "35"))


def _original(layout: str, folder: Path) -> bytes:
    if layout not in _ORIGINALS:
        folder.mkdir(parents=True, exist_ok=True)
        path, _ = w.write_layout(layout, folder, n=3)
        _ORIGINALS[layout] = path.read_bytes()
    return _ORIGINALS[layout]


def _one_line(err: Exception) -> None:
    assert str(err)
    assert "\n" not in str(err)


mutation = st.tuples(st.sampled_from(["flip", "cut", "insert"]),
                     st.floats(0.0, 1.0), st.binary(min_size=1, max_size=8))


def _mutate(data: bytes, ops: list[tuple[str, float, bytes]]) -> bytes:
    buf = bytearray(data)
    for kind, where, junk in ops:
        pos = int(where * max(len(buf) - 1, 0))
        if kind == "flip" and buf:
            buf[pos] ^= junk[0] or 0xFF
        elif kind == "cut":
            del buf[pos:]
        else:
            buf[pos:pos] = junk
    return bytes(buf)


@pytest.mark.parametrize("layout", ["ros1", "mcap-ros2", "mcap-ros1"])
@settings(max_examples=EXAMPLES, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(ops=st.lists(mutation, min_size=1, max_size=3))
def test_mutations_raise_only_paad_errors(tmp_path: Path, layout: str,
                                          ops: list[tuple[str, float, bytes]]) -> None:
    data = _mutate(_original(layout, tmp_path / "orig"), ops)
    target = tmp_path / ("fuzz.bag" if layout == "ros1" else "fuzz.mcap")
    target.write_bytes(data)
    try:
        with open_recording(target) as rec:
            info = rec.info
            n = sum(1 for _ in rec.messages(list(info.topics)))
            assert n <= info.message_count
    except PaadError as err:
        _one_line(err)
