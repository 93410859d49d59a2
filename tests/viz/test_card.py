"""paad-data card: the dataset card, its timeline and preview, on bags and on the synthetic set."""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from paad_data.cli.main import app
from typer.testing import CliRunner

from paad_data import names
from paad_data.extraction.run import extract
from paad_data.viz import timeline
from paad_data.viz.card import (
    SOURCE_RECORDING,
    SOURCE_SHARD,
    read_shards,
    recording_timeline,
    shard_timeline,
    write_card,
)

sys.path.insert(0, str(Path(__file__).parents[1] / "extract"))
sys.path.insert(0, str(Path(__file__).parents[1] / "interop"))
from bags import BagSpec, write_bag
from paad_set import make_rows, write_set

DISENGAGE_S = 6.0


@pytest.fixture
def bag_dataset(tmp_path):
    path = write_bag(tmp_path / "run.bag", BagSpec(duration_s=12.0, manual=[(DISENGAGE_S, 9.0)]))
    extract([path], tmp_path / "ds", workers=1)
    return path, tmp_path / "ds"


def _marks_s(fig) -> list[float]:
    """Where the figure's disengagement marks (red triangles) sit, in seconds."""
    ax = fig.axes[0]
    return [float(x) for line in ax.lines if line.get_marker() == "v"
            for x in line.get_xdata()]


def _span_colours(fig) -> set[str]:
    """The colours of the drive-mode bars drawn (matplotlib's hex, lower case)."""
    from matplotlib.colors import to_hex

    return {to_hex(c).lower() for coll in fig.axes[0].collections
            if type(coll).__name__ == "PolyCollection" for c in coll.get_facecolors()}


def _png(path: Path) -> np.ndarray:
    img = cv2.imread(str(path))
    assert img is not None and img.ndim == 3 and img.std() > 5
    return img


def test_card_lists_sources_and_draws_the_disengagement(bag_dataset):
    path, dataset = bag_dataset
    from paad_data.store.hashing import recording_sha256

    result = write_card(dataset)
    assert result.timeline_sources and set(result.timeline_sources.values()) == {SOURCE_RECORDING}
    text = result.readme.read_text()
    assert result.readme == dataset / names.CARD_FILE
    assert recording_sha256(path) in text
    assert "2022-04-15" in text and "/terrasentia/nav_mode" in text
    assert "[topics.camera]" in text  # the extraction config
    assert f"]({names.CARD_DIR}/{names.CARD_TIMELINE})" in text
    assert f"]({names.CARD_DIR}/{names.CARD_PREVIEW})" in text
    assert result.timeline == dataset / names.CARD_DIR / names.CARD_TIMELINE
    _png(result.timeline)
    # The disengagement mark sits at 6 s from the start; the manual period is drawn.
    row = recording_timeline(read_shards(dataset)[0])
    assert row is not None
    fig = timeline.timeline_figure([row])
    assert [round(t, 1) for t in _marks_s(fig)] == [DISENGAGE_S]
    assert timeline.COLOURS["manual"].lower() in _span_colours(fig)
    assert fig.axes[0].get_xlim()[1] == pytest.approx(12.0, abs=0.01)  # the recording
    preview_png = cv2.imread(str(result.preview))
    assert preview_png is not None and preview_png.shape[0] > 200


def test_card_without_the_recording_draws_what_the_shard_knows(bag_dataset, tmp_path):
    path, dataset = bag_dataset
    path.rename(tmp_path / "moved.bag")
    result = write_card(dataset, n_preview=0)
    assert set(result.timeline_sources.values()) == {SOURCE_SHARD}
    assert result.preview is None
    text = result.readme.read_text()
    assert "from the shard alone" in text and "## Preview" not in text
    _png(result.timeline)
    row = shard_timeline(read_shards(dataset)[0])
    fig = timeline.timeline_figure([row])
    # Estimated from the labels, to within a tick (1/3 s).
    (mark,) = _marks_s(fig)
    assert abs(mark - DISENGAGE_S) <= 0.34
    assert timeline.COLOURS["sampled"].lower() in _span_colours(fig)
    assert timeline.COLOURS["manual"].lower() not in _span_colours(fig)


def test_estimated_disengagements_from_labels():
    period = 1_000_000_000 // 3
    stamps = np.arange(10) * period
    labels = np.zeros((10, 10), np.uint8)
    for k in range(10):
        labels[k, max(0, 12 - k):] = 1  # a failure 12 ticks after the first
    assert timeline.estimated_disengagements(stamps, labels, period) == [12 * period]
    assert timeline.estimated_disengagements(stamps, np.zeros((10, 10)), period) == []


def test_card_on_an_imported_set_lists_the_published_split(tmp_path):
    from paad_data.interop.importer import import_paad

    csv_path, images = write_set(tmp_path / "src", make_rows(6))
    import_paad(csv_path, images, tmp_path / "ds", split_name="train")
    runner = CliRunner()
    result = runner.invoke(app, ["card", str(tmp_path / "ds"), "--n", "2"])
    assert result.exit_code == 0, result.output
    text = (tmp_path / "ds" / names.CARD_FILE).read_text()
    assert f"| {names.PUBLISHED_SPLIT_NAME} | train | 1970-01-01 | 6 |" in text
    assert "imported" in text


def test_card_renders_on_the_synthetic_set(tmp_path):
    synth = pytest.importorskip("paad_data.synth")
    recordings = synth.synthesize(tmp_path / "rec", days=2, recordings_per_day=1, minutes=0.3,
                                  fmt="bag", seed=0)
    extract(recordings, tmp_path / "ds", workers=1)
    result = write_card(tmp_path / "ds", n_preview=4)
    text = result.readme.read_text()
    for rec in recordings:
        assert rec.name in text
    _png(result.timeline)
    assert cv2.imread(str(result.preview)) is not None


@pytest.mark.parametrize("fmt", ["pdf", "svg"])
def test_card_writes_the_timeline_in_the_format_asked(bag_dataset, fmt):
    _, dataset = bag_dataset
    runner = CliRunner()
    result = runner.invoke(app, ["card", str(dataset), "--n", "0", "--figure-format", fmt])
    assert result.exit_code == 0, result.output
    figure = dataset / names.CARD_DIR / f"timeline.{fmt}"
    assert figure.stat().st_size > 1000
    text = (dataset / names.CARD_FILE).read_text()
    assert f"({names.CARD_DIR}/timeline.{fmt})" in text
    assert ("![" in text.split("## Timeline")[1].splitlines()[2]) == (fmt == "svg")


def test_a_card_in_another_format_replaces_the_earlier_pictures(bag_dataset) -> None:
    _, ds = bag_dataset
    write_card(ds, n_preview=2, figure_format="png")
    folder = ds / names.CARD_DIR
    (folder / "notes.txt").write_text("mine")  # not the card's: left alone
    first = sorted(p.name for p in folder.iterdir())
    assert "timeline.png" in first and "preview.png" in first
    write_card(ds, n_preview=0, figure_format="svg")
    names_now = sorted(p.name for p in folder.iterdir())
    assert "timeline.svg" in names_now and "notes.txt" in names_now
    assert not [n for n in names_now if n.endswith(".png")], names_now
    text = (ds / names.CARD_FILE).read_text()
    assert "timeline.svg" in text and "timeline.png" not in text


def test_a_card_folder_that_cannot_be_written_is_refused_before_any_work(bag_dataset) -> None:
    import subprocess

    _, ds = bag_dataset
    (ds / names.CARD_DIR).write_text("a file where the card's folder goes")
    done = subprocess.run([sys.executable, "-m", "paad_data", "card", str(ds), "--n", "2"],
                          capture_output=True, text=True, check=False)
    assert done.returncode == 2, done.stderr
    (line,) = done.stderr.strip().splitlines()
    assert line.startswith("paad-data: error: DATASET ") and "card: exists and is not a " \
        "folder" in line
    assert not (ds / names.CARD_FILE).exists()


def test_a_readme_that_cannot_be_written_is_refused_before_any_work(bag_dataset) -> None:
    import subprocess

    _, ds = bag_dataset
    (ds / names.CARD_FILE).mkdir()
    done = subprocess.run([sys.executable, "-m", "paad_data", "card", str(ds), "--n", "2"],
                          capture_output=True, text=True, check=False)
    assert done.returncode == 2, done.stderr
    (line,) = done.stderr.strip().splitlines()
    assert "README.md: is a folder" in line
    assert not (ds / names.CARD_DIR).exists()
