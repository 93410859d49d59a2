"""The extract progress view: rates over measured time only, never over a zero interval."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st
from paad_data.cli import extract as cli_extract
from paad_data.cli.extract import MIN_RATE_S, _ProgressView, rate_text

from paad_data.extraction.pipeline import Progress


@given(messages=st.integers(0, 10**9), elapsed_s=st.floats(0.0, 1e5))
def test_a_rate_is_shown_only_over_enough_time(messages: int, elapsed_s: float) -> None:
    text = rate_text(messages, elapsed_s)
    if messages == 0 or elapsed_s < MIN_RATE_S:
        assert text == "-"
    else:
        assert int(text.replace(",", "")) == pytest.approx(messages / elapsed_s, abs=1)


class Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def _rates(view: _ProgressView) -> dict[str, str]:
    return {t.description: t.fields["rate"] for t in view.progress.tasks}


def test_short_and_long_recordings(monkeypatch: pytest.MonkeyPatch) -> None:
    clock = Clock()
    monkeypatch.setattr(cli_extract.time, "perf_counter", clock)
    view = _ProgressView()
    clock.now += 0.01
    # A short recording: its only update is the last one, 900 messages at once.
    view.update(Progress("short.bag", messages=900, total_messages=900, done=True))
    assert _rates(view)["short.bag"] == "-"
    # A long one: 4096 messages per update, one update a second.
    for k in range(1, 4):
        view.update(Progress("long.bag", messages=4096 * k, total_messages=20_000))
        clock.now += 1.0
    assert _rates(view)["long.bag"] == "4,096"
    # Overall: every message since the view started: 900 + 12,288 by the last update, 2.01 s.
    assert _rates(view)["all"] == f"{(900 + 4096 * 3) / 2.01:,.0f}"
