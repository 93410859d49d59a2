"""The health monitor: fed every message the extraction reads, in the same pass.

Per message it keeps three integers (header stamp, receive time, the time alignment uses)
and runs one cheap content check per role: a camera frame is compared with the previous
one by length, then by bytes (a frozen driver republishes the same file); a frame much
smaller than the recent ones (or tiny for its size) is decoded at 1/8 scale to see
whether it is black or saturated; a LaserScan is looked at through 16 evenly spaced
beams, counted exactly only when these show a blinded or repeated scan; a plan is
compared with the previous one by its points' bytes. Runs of such messages become spans
as they end, so extraction can ask ``flagged_kind`` about a tick while it streams.
Everything else is computed at the end from the arrays (``paad_data.health.analyse``).
"""

from __future__ import annotations

import bisect
import struct
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from paad_data.config import HealthConfig
from paad_data.health import analyse
from paad_data.recording.raw import RawScan
from paad_data.store.frames import frame_size

_NS = 1_000_000_000
_PROBES = 16  # beams looked at per scan before counting them all
_SCAN_FLOATS_AT = 32  # RawScan.at + this: the first range (after 7 floats and the count)
_RANGE_MAX_AT = 24
# A black or white 320 x 240 JPEG at quality 85 holds about 0.02 bytes per pixel; a camera
# picture 0.2 or more.
_TINY_BYTES_PER_PX = 0.06
_INF = float("inf")


class Runs:
    """Consecutive messages for which a condition holds, as spans ``[start, end)``: start
    is the first such message's time, end the next message's time (the stream is fine
    again then). Only runs of at least ``min_ns`` are kept."""

    __slots__ = ("_n", "ends", "last_ns", "min_ns", "open_ns", "starts", "values")

    def __init__(self, min_ns: int) -> None:
        self.min_ns = min_ns
        self.starts: list[int] = []
        self.ends: list[int] = []
        self.values: list[int] = []  # messages in each run
        self.open_ns: int | None = None
        self.last_ns = 0
        self._n = 0

    def step(self, time_ns: int, on: bool) -> None:
        if on:
            if self.open_ns is None:
                self.open_ns = time_ns
                self._n = 0
            self._n += 1
            self.last_ns = time_ns
        elif self.open_ns is not None:
            self._close(time_ns)

    def _close(self, end_ns: int) -> None:
        assert self.open_ns is not None
        if end_ns - self.open_ns >= self.min_ns:
            self.starts.append(self.open_ns)
            self.ends.append(end_ns)
            self.values.append(self._n)
        self.open_ns = None

    def finish(self, period_ns: int) -> None:
        """End of the stream: a run still open ends one period after its last message."""
        if self.open_ns is not None:
            self._close(self.last_ns + period_ns)

    def holds(self, time_ns: int) -> bool:
        """Whether ``time_ns`` lies in a run kept so far, or in the open run once it is
        long enough to be kept."""
        if self.open_ns is not None and time_ns >= self.open_ns and (
                self.last_ns - self.open_ns >= self.min_ns):
            return True
        i = bisect.bisect_right(self.starts, time_ns) - 1
        return i >= 0 and time_ns < self.ends[i]

    def spans(self) -> list[tuple[int, int, int]]:
        return list(zip(self.starts, self.ends, self.values, strict=True))


class StreamLog:
    """One stream's times: header stamp (0: none), receive time, and the time alignment
    uses (-1: a duplicate, skipped)."""

    __slots__ = ("receive", "stamp", "time")

    def __init__(self) -> None:
        self.stamp: list[int] = []
        self.receive: list[int] = []
        self.time: list[int] = []


def _observer(log: StreamLog, check: Callable[[int, Any], None] | None
              ) -> Callable[[int, int, int | None, Any], None]:
    stamp, receive, time = log.stamp.append, log.receive.append, log.time.append

    def observe(stamp_ns: int, receive_ns: int, time_ns: int | None, view: Any) -> None:
        stamp(stamp_ns)
        receive(receive_ns)
        if time_ns is None:
            time(-1)
            return
        time(time_ns)
        if check is not None:
            check(time_ns, view)

    return observe


class Monitor:
    """Watches one recording's four roles; ``observers`` are the sample stage's hooks."""

    def __init__(self, config: HealthConfig, topics: dict[str, str]) -> None:
        self.config = config
        self.topics = dict(topics)  # role -> topic
        self.logs = {role: StreamLog() for role in topics}
        c = config
        self.runs: dict[str, Runs] = {
            "camera_frozen": Runs(round(c.frozen_camera_s * _NS)),
            "camera_black": Runs(0),
            "camera_saturated": Runs(0),
            "lidar_blinded": Runs(round(c.blinded_lidar_s * _NS)),
            "lidar_frozen": Runs(round(c.frozen_lidar_s * _NS)),
            "plan_stale": Runs(round(c.stale_plan_s * _NS)),
        }
        self._drop = [(kind, self.runs[kind]) for kind, on in c.drops().items() if on]
        r = self.runs
        self._cam_frozen, self._cam_black = r["camera_frozen"], r["camera_black"]
        self._cam_bright, self._blinded = r["camera_saturated"], r["lidar_blinded"]
        self._lidar_frozen = r["lidar_frozen"]
        self._checks = {"camera": self._camera, "lidar": self._lidar, "plan": self._plan}
        self._frame: Any = None
        self._frame_len = -1
        self._mean_len = 0.0
        self._black = self._bright = False
        self._tiny_len = -1.0
        self._scan_probe: tuple[float, ...] | None = None
        self._scan: tuple[Any, int, int] | None = None  # the last scan: bytes, first, count
        self._plan_bytes: bytes | None = None
        self._probes: dict[tuple[int, bool], struct.Struct] = {}
        self.frames_decoded = 0  # thumbnails decoded for the black/saturated check

    def observers(self) -> dict[str, Callable[[int, int, int | None, Any], None]]:
        """Per role, the hook the sample stage calls with each message it read: header
        stamp, receive time, its time (None: a duplicate) and its view. One closure per
        role, with its lists' appends bound: it runs for every message."""
        out = {}
        for role, log in self.logs.items():
            out[role] = _observer(log, self._checks.get(role))
        return out

    def observe(self, role: str, stamp_ns: int, receive_ns: int, time_ns: int | None,
                view: Any) -> None:
        """One message (the slow, general form of ``observers``)."""
        if role in self.logs:
            _observer(self.logs[role], self._checks.get(role))(stamp_ns, receive_ns,
                                                                time_ns, view)

    def flagged_kind(self, tick_ns: int) -> str | None:
        """The kind of a span (so far) holding this tick whose samples the config drops."""
        for kind, runs in self._drop:
            if runs.holds(tick_ns):
                return kind
        return None

    # -- content checks, one per role ------------------------------------------------

    def _camera(self, time_ns: int, view: Any) -> None:
        raw = type(view) is not memoryview and not isinstance(view, bytes)
        # A raw Image: compare its pixels.
        data = np.ascontiguousarray(view.data, dtype=np.uint8).tobytes() if raw else view
        n = len(data)
        same = n == self._frame_len and bytes(data) == bytes(self._frame)
        frozen = self._cam_frozen
        if same or frozen.open_ns is not None:  # a closed run's step(False) does nothing
            frozen.step(time_ns, same)
        self._frame, self._frame_len = data, n
        mean = self._mean_len
        dark = self._black or self._bright
        if self._tiny_len < 0:  # the first frame: how small a dark one would be
            size = None if raw else frame_size(data)
            self._tiny_len = _TINY_BYTES_PER_PX * size[0] * size[1] if size else 0.0
        # A black or saturated JPEG is far smaller than the frames before it (and tiny
        # for its size): only such a frame, or one after a dark one, is decoded, at 1/8
        # scale, grey. A raw Image is looked at every time (a strided view, no decode).
        if not same and (raw or n < 0.5 * mean or n < self._tiny_len or dark):
            self._black, self._bright = self._dark_frame(data, raw)
            dark = self._black or self._bright
        elif not same:
            self._black = self._bright = dark = False
        if dark or self._cam_black.open_ns is not None or self._cam_bright.open_ns is not None:
            self._cam_black.step(time_ns, self._black)
            self._cam_bright.step(time_ns, self._bright)
        if not dark:
            self._mean_len = float(n) if mean == 0.0 else 0.9 * mean + 0.1 * n

    def _dark_frame(self, data: Any, raw: bool) -> tuple[bool, bool]:
        """Whether a frame is black, and whether it is saturated (from a thumbnail)."""
        self.frames_decoded += 1
        if not raw:
            import cv2

            gray = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_REDUCED_GRAYSCALE_8)
        else:
            gray = np.frombuffer(data, np.uint8)[::64]
        level = self.config.dark_level
        black = gray is not None and gray.size > 0 and float(
            np.count_nonzero(gray <= level)) >= 0.95 * gray.size
        bright = gray is not None and gray.size > 0 and float(
            np.count_nonzero(gray >= 255 - level)) >= 0.95 * gray.size
        return black, bright

    def _lidar(self, time_ns: int, view: Any) -> None:
        if type(view) is RawScan:
            data, n, little = view.data, view.n_ranges, view.little
            first = view.at + _SCAN_FLOATS_AT
            range_max = struct.unpack_from("<f" if little else ">f", data,
                                           view.at + _RANGE_MAX_AT)[0]
        else:
            ranges = np.ascontiguousarray(view.ranges, dtype="<f4")
            data, n, little, first = ranges.tobytes(), len(ranges), True, 0
            range_max = float(view.range_max)
        probe_s = self._probe(n, little)
        probe = probe_s.unpack_from(data, first) if probe_s is not None else ()
        blinded = False
        # Every probe a finite range below range_max (max; and sum, which NaN poisons):
        # the usual case, decided in two C calls.
        if not probe or not (max(probe) < range_max and sum(probe) < _INF):
            bad = len(probe) - sum(map(range_max.__gt__, probe))
            if not probe or bad >= len(probe) // 2:  # maybe blinded: count every beam
                ranges = np.frombuffer(data, "<f4" if little else ">f4", n, first)
                good = int(np.count_nonzero(ranges < range_max))
                blinded = n > 0 and (n - good) >= self.config.blinded_fraction * n
        runs = self._blinded
        if blinded or runs.open_ns is not None:
            runs.step(time_ns, blinded)
        same = False
        last = self._scan
        if probe == self._scan_probe and not blinded and last is not None and last[2] == n:
            same = bytes(data[first:first + 4 * n]) == bytes(last[0][last[1]:last[1] + 4 * n])
        self._scan = (data, first, n)
        self._scan_probe = probe
        runs = self._lidar_frozen
        if same or runs.open_ns is not None:
            runs.step(time_ns, same)

    def _probe(self, n: int, little: bool) -> struct.Struct | None:
        key = (n, little)
        got = self._probes.get(key)
        if got is None and n >= _PROBES:
            step = n // _PROBES
            fmt = ("<" if little else ">") + ("f" + f"{4 * (step - 1)}x") * (_PROBES - 1) + "f"
            got = self._probes[key] = struct.Struct(fmt)
        return got

    def _plan(self, time_ns: int, view: Any) -> None:
        xy = view[1] if isinstance(view, tuple) else None
        if xy is None:
            return
        body = np.asarray(xy).tobytes()
        self.runs["plan_stale"].step(time_ns, body == self._plan_bytes)
        self._plan_bytes = body

    def finish(self, periods_ns: dict[str, int]) -> None:
        """End of the recording: close the open runs (each a period past its last message)."""
        role_of = {"camera": "camera", "lidar": "lidar", "plan": "plan"}
        for kind, runs in self.runs.items():
            runs.finish(periods_ns.get(role_of[kind.split("_")[0]], 0))

    def report(self, *, mode_times: Sequence[int], mode_auto: Sequence[bool],
               ages: dict[str, list[int]] | None, max_age_ns: dict[str, int],
               drops: dict[str, int], n_ticks: int, drop_runs: Sequence[Sequence[Any]],
               end_ns: int) -> dict[str, Any]:
        """The health report of the pass (JSON-ready): streams, ticks, findings."""
        cfg = self.config
        streams: dict[str, Any] = {}
        findings: list[dict[str, Any]] = []
        periods: dict[str, int] = {}
        for role, log in self.logs.items():
            time = np.asarray(log.time, dtype=np.int64)
            stats, found = analyse.stream_report(
                role, np.asarray(log.stamp, dtype=np.int64),
                np.asarray(log.receive, dtype=np.int64), time, cfg)
            periods[role] = analyse.median_period_ns(time[time >= 0])
            streams[role] = {"topic": self.topics[role], **stats}
            findings += found
        self.finish(periods)
        times = np.asarray(mode_times, dtype=np.int64)
        auto = np.asarray(mode_auto, dtype=bool)
        order = np.argsort(times, kind="stable")
        times, auto = times[order], auto[order]
        fails = {"camera_frozen": cfg.frozen_camera_fail_s, "camera_black": cfg.dark_camera_fail_s,
                 "camera_saturated": cfg.dark_camera_fail_s,
                 "lidar_blinded": cfg.blinded_lidar_fail_s,
                 "lidar_frozen": cfg.frozen_lidar_fail_s, "plan_stale": cfg.stale_plan_fail_s}
        for kind, runs in self.runs.items():
            spans = runs.spans()
            if kind == "plan_stale":  # only while the robot drives itself
                spans = analyse.clip_to(spans, analyse.autonomous_spans(times, auto, end_ns))
                spans = [s for s in spans if s[1] - s[0] >= runs.min_ns]
            findings += analyse.run_findings(kind, kind.split("_")[0], spans, fails[kind])
        findings += analyse.flapping(times, auto, cfg)
        ticks: dict[str, Any] = {}
        if ages is not None:
            ticks, found = analyse.tick_report(ages, max_age_ns, drops, n_ticks, cfg)
            findings += found
        findings, omitted = analyse.limit(findings)
        return {
            "version": analyse.HEALTH_VERSION,
            "streams": streams,
            "ticks": {"n_ticks": n_ticks, "roles": ticks},
            "dropped_ticks": [[int(a), int(b), str(r)] for a, b, r in
                              drop_runs[:analyse.MAX_LISTED * 4]],
            "thumbnails_decoded": self.frames_decoded,
            "findings": findings,
            "omitted": omitted,
        }
