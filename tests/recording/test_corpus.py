"""Every third-party recording under ../shared/corpus: a result or a PaadError, never a
traceback; where rosbags or the file's own index counts messages, they are yielded."""

from __future__ import annotations

from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader

from paad_data.errors import MessageTypeError, PaadError, RecordingError
from paad_data.recording import find_recordings, open_recording


def _rosbags_count(path: Path) -> int | None:
    """What rosbags' AnyReader says the recording holds, where it opens it at all."""
    try:
        with AnyReader([path]) as reader:
            return int(reader.message_count)
    except Exception:  # rosbags refuses many of these files; then there is nothing to check
        return None


def _names(err: Exception, path: Path, *more: str) -> None:
    text = str(err)
    assert str(path) in text
    assert "\n" not in text
    for part in more:
        assert part in text


def test_corpus(shared_dir: Path) -> None:
    corpus = shared_dir / "corpus"
    if not corpus.is_dir():
        pytest.skip("no corpus")
    paths = find_recordings([corpus])
    assert len(paths) >= 20
    opened = 0
    for path in paths:
        try:
            rec = open_recording(path)
        except PaadError as err:
            _names(err, path)
            continue
        opened += 1
        with rec:
            info = rec.info
            expected = _rosbags_count(path)
            if expected is not None:
                assert info.message_count >= expected, path
            for name, topic in info.topics.items():
                try:
                    n = sum(1 for _ in rec.messages([name]))
                except MessageTypeError as err:
                    _names(err, path, topic.msgtype)
                    continue
                except RecordingError as err:
                    _names(err, path)
                    continue
                assert n >= topic.count, (path, name)
    assert opened >= 20
