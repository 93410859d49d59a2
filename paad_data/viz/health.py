"""The health picture of one recording: a lane per stream (where it flowed, its gaps, and
its frozen, black, blinded or unchanged spans), a lane of dropped ticks by reason, and
stamp jumps as marks, on one time axis (seconds from the recording's start).

``health_lanes`` turns a shard's ``health`` attribute into the spans drawn (pure); the
figure is drawn from them, each kind as one collection whose ``gid`` is the kind.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from paad_data.viz import plot

if TYPE_CHECKING:
    from matplotlib.figure import Figure

_NS = 1_000_000_000
ROLES = ("camera", "lidar", "plan", "mode")
TICKS = "ticks"
COLOURS = {
    "flowing": "#D9D9D9", "gap": plot.BLACK,
    "camera_frozen": plot.BLUE, "camera_black": "#333333", "camera_saturated": plot.YELLOW,
    "lidar_blinded": plot.PURPLE, "lidar_frozen": plot.BLUE, "plan_stale": plot.ORANGE,
    "mode_flapping": plot.VERMILION,
    "stale_camera": plot.SKY, "stale_lidar": plot.PURPLE, "stale_plan": plot.ORANGE,
    "stale_mode": plot.VERMILION, "not_autonomous": "#B0B0B0", "censored_end": "#808080",
    "health_camera_frozen": plot.BLUE, "health_lidar_blinded": plot.PURPLE,
    "health_lidar_frozen": plot.BLUE, "health_plan_stale": plot.ORANGE,
}
LABELS = {
    "flowing": "messages flowing", "gap": "gap", "camera_frozen": "frozen (identical)",
    "camera_black": "black frames", "camera_saturated": "saturated frames",
    "lidar_blinded": "blinded scans", "lidar_frozen": "frozen (identical)",
    "plan_stale": "plan unchanged (autonomous)", "mode_flapping": "mode flapping",
    "stale_camera": "dropped: camera stale", "stale_lidar": "dropped: LiDAR stale",
    "stale_plan": "dropped: plan stale", "stale_mode": "dropped: mode stale",
    "not_autonomous": "dropped: manual", "censored_end": "dropped: end of recording",
}
_SPAN_KINDS = ("camera_frozen", "camera_black", "camera_saturated", "lidar_blinded",
               "lidar_frozen", "plan_stale", "mode_flapping")


@dataclass(frozen=True)
class Lane:
    """One row of the picture: spans ``(start_ns, end_ns, kind)`` and marks ``(t_ns, kind)``."""

    name: str
    spans: list[tuple[int, int, str]] = field(default_factory=list)
    marks: list[tuple[int, str]] = field(default_factory=list)


def health_lanes(health: dict[str, Any]) -> list[Lane]:
    """The lanes of a health report: camera, LiDAR, plan, mode, then the dropped ticks."""
    streams = health.get("streams", {})
    lanes = []
    for role in ROLES:
        s = streams.get(role) or {}
        spans: list[tuple[int, int, str]] = []
        if "first_ns" in s:
            spans.append((int(s["first_ns"]), int(s["last_ns"]), "flowing"))
        spans += [(int(a), int(b), "gap") for a, b in s.get("gap_list", [])]
        spans += [(int(f["start_ns"]), int(f["end_ns"]), f["kind"])
                  for f in health.get("findings", [])
                  if f["stream"] == role and f["kind"] in _SPAN_KINDS]
        marks = [(int(f["start_ns"]), f["kind"]) for f in health.get("findings", [])
                 if f["stream"] == role and f["kind"] in ("stamp_jump", "stamp_backwards")]
        lanes.append(Lane(role, spans, marks))
    lanes.append(Lane(TICKS, [(int(a), int(b), str(r))
                              for a, b, r in health.get("dropped_ticks", [])]))
    return lanes


def health_figure(health: dict[str, Any], start_ns: int, *, title: str = "") -> Figure:
    """The picture of ``health_lanes``; x in seconds from ``start_ns``."""
    import matplotlib.patches as mpatches
    from matplotlib.lines import Line2D

    lanes = health_lanes(health)
    period = _NS / 3
    with plot.styled():
        fig = plot.new_figure(11.0, 3.4)
        ax = fig.subplots()
        seen: dict[str, Any] = {}
        end_s = 1.0
        for k, lane in enumerate(lanes):
            y = -float(k)
            kinds = sorted({kind for _, _, kind in lane.spans},
                           key=lambda c: (c != "flowing", c != "gap", c))
            for kind in kinds:
                bars = []
                for a, b, c in lane.spans:
                    if c != kind:
                        continue
                    # a dropped-tick run of one tick is drawn a tick wide
                    width = max(b - a, period if lane.name == TICKS else 0) / _NS
                    bars.append(((a - start_ns) / _NS, width))
                    end_s = max(end_s, (b - start_ns) / _NS)
                height = 0.5 if kind == "flowing" else 0.36
                coll = ax.broken_barh(bars, (y - height / 2, height), linewidth=0,
                                      facecolors=COLOURS.get(kind, plot.GREY))
                coll.set_gid(f"{lane.name}:{kind}")
                seen.setdefault(kind, COLOURS.get(kind, plot.GREY))
            if lane.marks:
                xs = [(t - start_ns) / _NS for t, _ in lane.marks]
                ax.plot(xs, [y + 0.32] * len(xs), linestyle="none", marker="v", markersize=7,
                        color=plot.VERMILION, gid=f"{lane.name}:stamp_jump")
                seen.setdefault("stamp_jump", plot.VERMILION)
        plot.style_lanes(ax, [lane.name if lane.name != TICKS else "3 Hz ticks"
                              for lane in lanes], end_s, pad=0.4)
        if title:
            ax.set_title(title, loc="left")
        handles: list[Any] = [mpatches.Patch(color=c, label=LABELS.get(k, k))
                              for k, c in seen.items() if k != "stamp_jump"]
        if "stamp_jump" in seen:
            handles.append(Line2D([], [], color=plot.VERMILION, marker="v", linestyle="none",
                                  label="stamps jump"))
        fig.legend(handles=handles, loc="outside lower center", ncols=min(len(handles), 5))
    return fig


def save_health_figure(health: dict[str, Any], start_ns: int, path: Path, *,
                       title: str = "") -> Path:
    """Write ``health_figure`` to ``path`` (.png, .pdf or .svg)."""
    return plot.save_figure(health_figure(health, start_ns, title=title), path)
