"""``paad-data card``: DATASET/README.md, a dataset card.

It lists the source recordings (hashes, days, topics), the extraction config, the
datapoints and anomalies per day and the split folders, and shows a timeline of each
recording's autonomous and manual periods and disengagements, each recording's health
(a table, and a picture of its streams), and a preview grid. The
drive mode is not stored in the shards: it is re-read from each recording still at its
recorded path (same size); otherwise the timeline shows what the shard knows (the
datapoints kept, and the disengagements their labels imply), and says so.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from paad_data import names
from paad_data.align.labels import disengagements
from paad_data.config import ExtractConfig, config_to_toml
from paad_data.errors import PaadError
from paad_data.health import report as health_report
from paad_data.recording import open_recording
from paad_data.sample.builder import read_drive_mode
from paad_data.store import layout
from paad_data.viz import health as health_figure
from paad_data.viz import plot, preview, timeline

log = logging.getLogger(__name__)
_NS = 1_000_000_000
SOURCE_RECORDING = "recording"
SOURCE_SHARD = "shard"


@dataclass(frozen=True)
class ShardFacts:
    """What the card needs of one shard: its attributes, stamps and labels."""

    shard: str
    attrs: dict[str, Any]
    stamps_ns: npt.NDArray[np.int64]
    labels: npt.NDArray[np.uint8]

    @property
    def anomalous(self) -> npt.NDArray[np.bool_]:
        return np.asarray(self.labels.astype(bool).any(axis=1))

    @property
    def config(self) -> dict[str, Any]:
        return dict(self.attrs.get(names.ATTR_CONFIG) or {})

    @property
    def period_ns(self) -> int:
        rate = float((self.config.get("sampling") or {}).get("rate_hz", 3.0))
        return round(_NS / rate)

    @property
    def imported(self) -> bool:
        return bool((self.attrs.get(names.ATTR_SOURCE) or {}).get("format"))


@dataclass(frozen=True)
class CardResult:
    readme: Path
    timeline: Path
    preview: Path | None
    timeline_sources: dict[str, str] = field(default_factory=dict)  # shard -> where from


def read_shards(dataset: Path) -> list[ShardFacts]:
    """Every shard the index names, in name order."""
    index = layout.read_index(dataset)
    out = []
    for shard in sorted(set(index[names.COL_SHARD].to_pylist())):
        group = layout.open_shard(dataset, shard)
        out.append(ShardFacts(shard, group.attrs.asdict(),
                              np.asarray(group[names.ARR_STAMP][:], dtype=np.int64),
                              np.asarray(group[names.ARR_LABEL][:], dtype=np.uint8)))
    return out


def _size(path: Path) -> int:
    if path.is_file():
        return path.stat().st_size
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def recording_timeline(facts: ShardFacts) -> timeline.TimelineRow | None:
    """The drive-mode timeline re-read from the recording, or None when it is not at its
    recorded path any more (or changed size, or cannot be read)."""
    rec = facts.attrs.get(names.ATTR_RECORDING) or {}
    path = Path(str(rec.get("path", "")))
    if facts.imported or not path.exists() or _size(path) != rec.get("size"):
        return None
    try:
        config = ExtractConfig.from_dict(facts.config, source=f"shard {facts.shard}")
        topic = str(facts.attrs[names.ATTR_TOPICS]["mode"]["topic"])
        with open_recording(path) as reader:
            start_ns, end_ns = reader.info.start_ns, reader.info.end_ns
            mode_log = read_drive_mode(path, reader, config, topic)
        times, auto = mode_log.times, mode_log.auto
    except (PaadError, KeyError, TypeError) as err:
        log.warning("%s: drive mode not re-read from %s (%s)", facts.shard, path, err)
        return None
    order = np.argsort(np.asarray(times, dtype=np.int64), kind="stable")
    t_ns = np.asarray(times, dtype=np.int64)[order]
    a = np.asarray(auto, dtype=bool)[order]
    marks = [(int(t), "disengagement") for t in disengagements(t_ns, a)]
    return timeline.TimelineRow(
        str(rec.get("name", facts.shard)), start_ns, end_ns, timeline.mode_spans(t_ns, a, end_ns),
        marks, facts.stamps_ns, facts.anomalous, note="drive mode re-read from the recording",
    )


def shard_timeline(facts: ShardFacts) -> timeline.TimelineRow:
    """What the shard alone tells: the runs of datapoints kept and the disengagements
    their labels imply (estimated to within one tick)."""
    rec = facts.attrs.get(names.ATTR_RECORDING) or {}
    period = facts.period_ns
    start = int(facts.attrs.get(names.ATTR_START_NS, facts.stamps_ns[0]))
    end = int(facts.stamps_ns[-1]) + period * max(facts.labels.shape[1], 1)
    marks = [(t, "disengagement") for t in
             timeline.estimated_disengagements(facts.stamps_ns, facts.labels, period)]
    note = ("imported: no drive mode, placeholder times" if facts.imported
            else "from the shard alone (mode not re-read)")
    return timeline.TimelineRow(
        str(rec.get("name", facts.shard)), start, end,
        timeline.sampled_spans(facts.stamps_ns, period), marks, facts.stamps_ns,
        facts.anomalous, note=note,
    )


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out.extend("| " + " | ".join(r) + " |" for r in rows)
    return [*out, ""]


def _counts(d: dict[str, Any]) -> str:
    return ", ".join(f"{k} {v}" for k, v in sorted(d.items())) or "none"


def _pct(a: int, n: int) -> str:
    return f"{100.0 * a / n:.1f} %" if n else "-"


def per_day_rows(shards: list[ShardFacts]) -> list[list[str]]:
    """``day, recordings, datapoints, anomalous, share`` rows plus a total row."""
    days: dict[str, list[int]] = {}
    for f in shards:
        d = days.setdefault(str(f.attrs.get(names.ATTR_DAY)), [0, 0, 0])
        d[0] += 1
        d[1] += len(f.stamps_ns)
        d[2] += int(f.anomalous.sum())
    rows = [[day, str(r), str(n), str(a), _pct(a, n)] for day, (r, n, a) in sorted(days.items())]
    r, n, a = (sum(v[i] for v in days.values()) for i in range(3))
    return [*rows, ["**all**", str(r), str(n), str(a), _pct(a, n)]]


def _splits_section(dataset: Path) -> list[str]:
    root = dataset / names.SPLITS_DIR
    found = sorted(root.glob(f"**/{names.SPLIT_SUMMARY_FILE}")) if root.is_dir() else []
    rows = []
    for summary_path in found:
        if any(p.startswith(names.TMP_PREFIX) for p in summary_path.relative_to(root).parts):
            continue
        try:
            summary = json.loads(summary_path.read_text(encoding="utf-8"))
        except ValueError:
            continue
        folder = summary_path.parent.relative_to(root).as_posix()
        for split, info in (summary.get("splits") or {}).items():
            before, after = info.get("before", {}), info.get("after", {})
            rows.append([folder, split, ", ".join(info.get("days", [])),
                         str(before.get("datapoints", "")), str(before.get("anomalous", "")),
                         str(after.get("datapoints", "")), str(after.get("mirrored", ""))])
    if not rows:
        return ["No split folder yet: see `paad-data split`.", ""]
    return _table(["folder", "split", "days", "datapoints", "anomalous", "used", "mirrored"],
                  rows)


def _topics_section(shards: list[ShardFacts]) -> list[str]:
    roles = ("camera", "lidar", "plan", "mode")
    rows = []
    for f in shards:
        topics = f.attrs.get(names.ATTR_TOPICS) or {}
        rec = (f.attrs.get(names.ATTR_RECORDING) or {}).get("name", f.shard)
        cells = [topics.get(r) or {} for r in roles]
        rows.append([str(rec)] + [f"`{c.get('topic', '?')}` ({c.get('type', '?')})"
                                  for c in cells])
    return _table(["recording", *roles], rows)


def _config_section(shards: list[ShardFacts]) -> list[str]:
    groups: dict[str, list[ShardFacts]] = {}
    for f in shards:
        groups.setdefault(str(f.attrs.get(names.ATTR_CONFIG_HASH)), []).append(f)
    out = []
    for digest, members in groups.items():
        who = ", ".join(str((m.attrs.get(names.ATTR_RECORDING) or {}).get("name")) for m in members)
        out.append(f"Config `{digest[:12]}` (used for: {who}):")
        out.append("")
        try:
            text = config_to_toml(ExtractConfig.from_dict(members[0].config))
        except PaadError:
            text = json.dumps(members[0].config, indent=2)
        out.extend(["```toml", text.rstrip(), "```", ""])
    return out


def _health_section(shards: list[ShardFacts], pictures: dict[str, str]) -> list[str]:
    """Per recording: its findings (failing ones counted), each stream's rate and largest
    gap, the share of ticks each stream cost; then each recording's picture."""
    rows = []
    for f in shards:
        rec = (f.attrs.get(names.ATTR_RECORDING) or {}).get("name", f.shard)
        h = f.attrs.get(names.ATTR_HEALTH)
        if not h:
            rows.append([str(rec), "not measured (extracted before health, or with it off)",
                         "-", "-", "-", "-", "-"])
            continue
        cells = []
        for role in ("camera", "lidar", "plan", "mode"):
            st = h["streams"].get(role) or {}
            cost = ((h.get("ticks") or {}).get("roles") or {}).get(role, {})
            cells.append(f"{st.get('rate_hz') or '-'} Hz, gap {st.get('largest_gap_s', '-')} s"
                         f", stale {100 * cost.get('stale_fraction', 0):.1f} %")
        fails = len(health_report.failing(h))
        rows.append([str(rec), health_report.summary_line(h, most=6) or "-",
                     str(fails), *cells])
    out = _table(["recording", "findings", "fail", "camera", "lidar", "plan", "mode"], rows)
    out += ["Thresholds and what to do about each finding: docs/health.md. Per stream: its "
            "rate, largest gap between messages, and the share of 3 Hz ticks dropped because "
            "it was stale.", ""]
    for f in shards:
        if f.shard in pictures:
            rec = (f.attrs.get(names.ATTR_RECORDING) or {}).get("name", f.shard)
            out += [_figure_link(f"health of {rec}", f"{names.CARD_DIR}/{pictures[f.shard]}"),
                    ""]
    if pictures:
        out += ["Per stream: grey where messages flowed, black gaps, coloured spans where it "
                "was frozen, black, blinded or unchanged; red triangles where its stamps jump; "
                "bottom row: the 3 Hz ticks dropped, by reason.", ""]
    return out


def card_markdown(dataset: Path, shards: list[ShardFacts], sources: dict[str, str],
                  *, has_preview: bool, timeline_file: str = names.CARD_TIMELINE,
                  health_pictures: dict[str, str] | None = None) -> str:
    """The card's text (pure, given what was read)."""
    meta = layout.read_dataset_meta(dataset)
    n = sum(len(f.stamps_ns) for f in shards)
    a = sum(int(f.anomalous.sum()) for f in shards)
    days = sorted({str(f.attrs.get(names.ATTR_DAY)) for f in shards})
    lines = [
        f"# Dataset card: {dataset.resolve().name}", "",
        f"Written by `paad-data card` (dataset format {meta.get('format_version', '?')}, "
        f"written by paad-data {meta.get('paad_data_version', '?')}). See "
        "docs/dataset-format.md for the layout.", "",
        f"**{n} datapoints, {a} anomalous ({_pct(a, n)}), from {len(shards)} recording(s) "
        f"over {len(days)} day(s).**", "",
        "## Datapoints per day", "",
        *_table(["day", "recordings", "datapoints", "anomalous", "anomalous share"],
                per_day_rows(shards)),
        "## Source recordings", "",
    ]
    rows = []
    for f in shards:
        rec = f.attrs.get(names.ATTR_RECORDING) or {}
        rows.append([str(rec.get("name")), str(f.attrs.get(names.ATTR_DAY)),
                     f"`{rec.get('sha256', '?')}`", str(len(f.stamps_ns)),
                     str(int(f.anomalous.sum())), _counts(f.attrs.get(names.ATTR_DROPS) or {}),
                     _counts(f.attrs.get(names.ATTR_SKIPS) or {}), f"`{f.shard}`"])
    lines += _table(["recording", "day", "sha256", "datapoints", "anomalous", "dropped ticks",
                     "skipped messages", "shard"], rows)
    lines += ["Recorded paths:", ""]
    lines += [f"- `{(f.attrs.get(names.ATTR_RECORDING) or {}).get('path')}`" for f in shards]
    lines += ["", "## Recording health", "", *_health_section(shards, health_pictures or {})]
    lines += ["## Topics", "", *_topics_section(shards), "## Extraction config", "",
              *_config_section(shards), "## Splits", "", *_splits_section(dataset),
              "## Timeline", "",
              _figure_link("autonomous and manual periods", f"{names.CARD_DIR}/{timeline_file}"),
              "",
              "Green: autonomous; orange: manual; red marks: disengagements; ticks under each "
              "bar: the datapoints kept (red: anomalous). Blue bars: runs of datapoints, where "
              "the drive mode was not re-read.", ""]
    for f in shards:
        name = (f.attrs.get(names.ATTR_RECORDING) or {}).get("name")
        how = ("drive mode re-read from the recording" if sources[f.shard] == SOURCE_RECORDING
               else "from the shard alone (the recording is not at its recorded path, or this "
                    "shard was imported): datapoints kept, disengagements estimated from labels")
        lines.append(f"- {name}: {how}")
    lines.append("")
    if has_preview:
        lines += ["## Preview", "",
                  f"![datapoints]({names.CARD_DIR}/{names.CARD_PREVIEW})", "",
                  "Camera image with the planned path (green to red by the label of each step, "
                  "a red cross at the first failure step) and the LiDAR scan from above.", ""]
    return "\n".join(lines)


def _figure_link(alt: str, target: str) -> str:
    """An image in Markdown; a PDF, which Markdown viewers do not show inline, as a link."""
    if target.endswith(".pdf"):
        return f"[{alt} (PDF)]({target})"
    return f"![{alt}]({target})"


def write_card(dataset: Path, *, n_preview: int = 8, seed: int = 0,
               reread: bool = True, figure_format: str = "png") -> CardResult:
    """Write DATASET/README.md with DATASET/card/timeline.png (or .pdf, .svg: the
    ``figure_format``) and preview.png (an image: always PNG)."""
    plot.check_format(figure_format)
    dataset = Path(dataset)
    shards = read_shards(dataset)
    folder = dataset / names.CARD_DIR
    folder.mkdir(exist_ok=True)
    rows, sources = [], {}
    for f in shards:
        row = recording_timeline(f) if reread else None
        sources[f.shard] = SOURCE_RECORDING if row is not None else SOURCE_SHARD
        rows.append(row if row is not None else shard_timeline(f))
    timeline_file = plot.with_format(folder / names.CARD_TIMELINE, figure_format)
    timeline.save_timeline(
        rows, timeline_file,
        title=f"{dataset.resolve().name}: drive mode and datapoints per recording")
    preview_png: Path | None = None
    if n_preview > 0 and shards:
        preview_png = folder / names.CARD_PREVIEW
        preview.preview_dataset(dataset, preview_png, n=n_preview, which=preview.Which.MIXED,
                                seed=seed, cols=2, scale=0.75)
    pictures = {}
    for f in shards:
        h = f.attrs.get(names.ATTR_HEALTH)
        if h and h.get("streams"):
            target = plot.with_format(folder / f"health-{f.shard}.png", figure_format)
            rec = (f.attrs.get(names.ATTR_RECORDING) or {}).get("name", f.shard)
            health_figure.save_health_figure(
                h, int(f.attrs.get(names.ATTR_START_NS, 0)), target,
                title=f"{rec}: {health_report.summary_line(h, most=2)}")
            pictures[f.shard] = target.name
    text = card_markdown(dataset, shards, sources, has_preview=preview_png is not None,
                         timeline_file=timeline_file.name, health_pictures=pictures)
    readme = dataset / names.CARD_FILE
    tmp = readme.with_name(f"{names.TMP_PREFIX}{readme.name}")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(readme)
    written = {timeline_file.name, *pictures.values()}
    if preview_png is not None:
        written.add(preview_png.name)
    _remove_stale(folder, written)
    return CardResult(readme, timeline_file, preview_png, sources)


def _remove_stale(folder: Path, written: set[str]) -> None:
    """Remove the card's pictures of an earlier run that this one did not write (another
    ``--figure-format``, a shard gone, no preview): the folder holds this card only."""
    stems = (Path(names.CARD_TIMELINE).stem, "health-")
    for path in folder.iterdir():
        if path.name in written or not path.is_file():
            continue
        ours = (path.name == names.CARD_PREVIEW
                or (path.suffix.lstrip(".") in {f.value for f in plot.FigureFormat}
                    and (path.stem == stems[0] or path.stem.startswith(stems[1]))))
        if ours:
            path.unlink(missing_ok=True)
