"""paad-data preview: the datapoint tile, the grid, and a recording's frame at --at."""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from paad_data.cli.main import app
from typer.testing import CliRunner

from paad_data import names
from paad_data.errors import SplitError, UsageError
from paad_data.extraction.run import extract
from paad_data.render.projection import project_path
from paad_data.store import layout
from paad_data.viz import preview
from paad_data.viz.frame import preview_frame, sample_at

sys.path.insert(0, str(Path(__file__).parents[1] / "extract"))
sys.path.insert(0, str(Path(__file__).parents[1] / "interop"))
import itertools

from bags import BagSpec, write_bag
from paad_set import make_rows, write_set

PATH = np.stack([np.linspace(0.9, 2.5, 9), 0.25 * np.sin(np.linspace(0, 2, 9))], axis=1)


def _segment_distance(points: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Distance of each pixel centre ``points`` (K, 2) to the polyline ``uv`` (M, 2)."""
    best = np.full(len(points), np.inf)
    for a, b in itertools.pairwise(uv):
        d = b - a
        t = np.clip(((points - a) @ d) / max(d @ d, 1e-12), 0, 1)
        best = np.minimum(best, np.linalg.norm(points - (a + t[:, None] * d), axis=1))
    return best


def test_drawn_path_pixels_fall_where_project_path_puts_them():
    label = np.zeros(10, np.uint8)
    label[6:] = 1  # points 5.. fail; the first failing point is point 5
    point = preview.Datapoint(np.zeros((240, 320, 3), np.uint8), PATH.astype(np.float32),
                              np.full(1081, 5.0, np.float32), label)
    tile = preview.datapoint_tile(point)
    assert tile.shape == (240 + preview.CAPTION_PX, 320 + preview.LIDAR_PX, 3)
    camera = tile[:240, :320].astype(int)
    uv = project_path(PATH)
    assert len(uv) == 9
    for i, (u, v) in enumerate(uv):
        r, g, b = camera[round(v), round(u)]
        if i < 5:
            assert g > 150 and r < 100, (i, r, g, b)  # green: normal step
        elif i > 5 and np.abs(uv[i] - uv[5]).max() > 10:  # clear of the cross at point 5
            assert r > 150 and g < 100, (i, r, g, b)  # red: failing step
    drawn = np.argwhere(camera.sum(axis=2) > 0)[:, ::-1].astype(float)  # (u, v)
    far = _segment_distance(drawn, uv) > preview.PATH_PX + 1.5
    cross_u, cross_v = uv[5]
    near_cross = np.abs(drawn - [cross_u, cross_v]).max(axis=1) <= 11  # arms 7 px, 5 px wide
    assert not (far & ~near_cross).any()  # every other drawn pixel lies on the path
    assert (camera[round(cross_v) - 6 : round(cross_v) + 7, round(cross_u)] > 0).any()


def test_cross_below_the_view_is_clamped_into_the_image():
    label = np.ones(10, np.uint8)  # failing now: point 0, 0.2 m ahead, is below the image
    xy = np.stack([0.2 * np.arange(1, 10), np.zeros(9)], axis=1)
    img = preview.draw_path(np.zeros((240, 320, 3), np.uint8), xy, label)
    red = (img[:, :, 0] > 200) & (img[:, :, 1] < 60)
    rows = np.flatnonzero(red.any(axis=1))
    assert rows.size and rows.max() >= 225  # the cross sits at the bottom edge


def test_lidar_view_puts_beams_at_their_angles():
    size, scale = preview.LIDAR_PX, preview.LIDAR_PX / (preview.LIDAR_RANGE_M + 1)
    cx, cy = size / 2, size - scale
    for beam, (dc, dr) in {540: (0, -1), 180: (1, 0), 900: (-1, 0)}.items():
        ranges = np.zeros(1081, np.float32)  # 0: no return, not drawn
        ranges[beam] = 1.5
        img = preview.lidar_view(ranges)
        col, row = round(cx + dc * 1.5 * scale), round(cy + dr * 1.5 * scale)
        assert tuple(img[row, col]) == preview.INK, beam


@given(st.lists(st.booleans(), min_size=0, max_size=60), st.integers(1, 20),
       st.sampled_from(list(preview.Which)), st.integers(0, 5))
def test_choose_rows_picks_distinct_rows_of_the_asked_kind(flags, n, which, seed):
    anomalous = np.asarray(flags, dtype=bool)
    rows = preview.choose_rows(anomalous, n, which, seed)
    assert rows == sorted(set(rows)) and len(rows) <= n
    if which is preview.Which.ANOMALOUS:
        assert anomalous[rows].all() and len(rows) == min(n, anomalous.sum())
    elif which is preview.Which.NORMAL:
        assert not anomalous[rows].any() and len(rows) == min(n, (~anomalous).sum())
    else:
        assert len(rows) == min(n, len(flags))


@pytest.fixture(scope="module")
def imported(tmp_path_factory):
    from paad_data.interop.importer import import_paad

    root = tmp_path_factory.mktemp("imported")
    csv_path, images = write_set(root / "src", make_rows(12))
    import_paad(csv_path, images, root / "ds", split_name="train")
    return root / "ds"


def test_preview_grid_size_and_path_pixels_in_the_png(imported, tmp_path):
    out = tmp_path / "grid.png"
    result = preview.preview_dataset(imported, out, n=5, cols=3, seed=1)
    png = cv2.cvtColor(cv2.imread(str(out)), cv2.COLOR_BGR2RGB)
    th, tw = 240 + preview.CAPTION_PX, 320 + preview.LIDAR_PX
    assert png.shape == (preview.HEADER_PX + 2 * th + 3 * preview.GAP_PX,
                         3 * tw + 4 * preview.GAP_PX, 3)
    assert result.size == (png.shape[1], png.shape[0]) and len(result.rows) == 5
    index = layout.read_index(imported)
    group = layout.open_shard(imported, index[names.COL_SHARD][0].as_py())
    for k, (_, row, _) in enumerate(result.rows):
        y0, x0 = preview.tile_origin(k, 3, (th, tw))
        label = np.asarray(group[names.ARR_LABEL][row])
        xy = np.asarray(group[names.ARR_PATH_XY][row])
        for i, u, v in preview.path_points(xy):
            if not (0 <= u < 320 and 0 <= v < 240):
                continue
            expect = preview.step_colour(preview.point_scores(label, 9)[i])
            got = png[y0 + round(v), x0 + round(u)].astype(int)
            assert np.abs(got - expect).max() <= 40 or label[i + 1:].any(), (k, i, got, expect)


def test_preview_errors(imported, tmp_path):
    with pytest.raises(UsageError, match=r"\.png"):
        preview.preview_dataset(imported, tmp_path / "grid.gif")
    with pytest.raises(SplitError, match="no such split file"):
        preview.preview_dataset(imported, tmp_path / "g.png", split_file=tmp_path / "x.parquet")


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    root = tmp_path_factory.mktemp("bag")
    path = write_bag(root / "run.bag", BagSpec(duration_s=12.0, manual=[(6.0, 9.0)]))
    extract([path], root / "ds", workers=1)
    return path, root / "ds"


def test_frame_at_is_the_sample_extraction_wrote(bag, tmp_path):
    path, dataset = bag
    frame = preview_frame(path, 3.0, tmp_path / "frame.png")
    index = layout.read_index(dataset)
    group = layout.open_shard(dataset, index[names.COL_SHARD][0].as_py())
    stamps = np.asarray(group[names.ARR_STAMP][:])
    (row,) = np.flatnonzero(stamps == frame.tick_ns)
    assert abs(frame.tick_ns - frame.at_ns) <= 1e9 / 3
    for name in (names.ARR_IMAGE, names.ARR_PATH_IMAGE, names.ARR_PATH_XY, names.ARR_LIDAR,
                 names.ARR_LABEL):
        np.testing.assert_array_equal(frame.arrays[name], group[name][row], err_msg=name)
    png = cv2.imread(str(tmp_path / "frame.png"))
    assert png.shape == (240 + preview.CAPTION_PX + 128, 320 + preview.LIDAR_PX, 3)
    path_image = png[240 + preview.CAPTION_PX :, :320, 0]
    np.testing.assert_array_equal(path_image, group[names.ARR_PATH_IMAGE][row])


def test_frame_in_manual_mode_or_past_the_end_is_refused(bag):
    path, _ = bag
    with pytest.raises(UsageError, match="manual mode"):
        sample_at(path, 7.5)
    with pytest.raises(UsageError, match="lasts"):
        sample_at(path, 99.0)


def test_cli_preview_dataset_and_recording(bag, tmp_path):
    path, dataset = bag
    runner = CliRunner()
    result = runner.invoke(app, ["preview", str(dataset), "--n", "3", "--anomalous", "-o",
                                 str(tmp_path / "p.png")])
    assert result.exit_code == 0, result.output
    assert cv2.imread(str(tmp_path / "p.png")) is not None
    result = runner.invoke(app, ["preview", str(path), "--at", "2", "-o", str(tmp_path / "f.png")])
    assert result.exit_code == 0, result.output
    assert "2.0" in result.stdout
    result = runner.invoke(app, ["preview", str(path), "-o", str(tmp_path / "f.png")])
    assert isinstance(result.exception, UsageError)


def test_times_shown_are_never_minus_zero() -> None:
    from paad_data.viz.frame import seconds_after

    assert f"{seconds_after(0, 3_000_000):.2f}" == "0.00"  # a tick 3 ms before the start
    assert f"{seconds_after(1_234_000_000, 0):.2f}" == "1.23"
    assert f"{seconds_after(0, 20_000_000):.2f}" == "-0.02"


@pytest.mark.parametrize("suffix", [".png", ".jpg", ".jpeg", ".JPG"])
def test_a_picture_is_written_with_its_formats_flags_only(tmp_path, capfd, suffix) -> None:
    """OpenCV writes on stderr itself ("[ WARN:0@...] ... An unsupported key(16) was
    specified") when a JPEG write gets the PNG compression flag."""
    rgb = np.zeros((24, 32, 3), np.uint8)
    rgb[:, :16] = (200, 30, 10)
    path = tmp_path / f"picture{suffix}"
    capfd.readouterr()
    preview.write_png(path, rgb)
    assert capfd.readouterr().err == ""
    back = cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)
    error = np.abs(back.astype(int) - rgb)
    assert error.max() == 0 if suffix == ".png" else error.mean() < 3  # JPEG at quality 95
