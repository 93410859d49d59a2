"""Damage inside an otherwise good recording: every damaged message is skipped, counted per
reason in the shard's ``skips`` attribute and warned about; every usable sample is kept."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import zarr

from paad_data import names
from paad_data.extraction.run import extract
from paad_data.store import layout
from paad_data.store.index import complete_shards
from paad_data.synth.messages import typestore
from tests.faults import corpus as c
from tests.faults.conftest import Cli, Synthetic

WRONG_BEAMS = {40, 41, 120, 200, 280}
DUPLICATED_SCANS = {60, 300}
GARBLED_SCAN = 150  # bytes that do not deserialise at all
SHORT_PLANS = {10: 1, 30: 0}  # index: pose count
NAN_PLANS = {50: 4, 51: 0, 55: 15}  # index: the pose set to NaN (15 is past the 9 used)
FEW_POSES = 20  # 5 poses: kept, NaN rows past its end
PLAN_BACKWARDS = 80
MODE_JUMP = 70
EXPECTED = {
    "undecodable_image": 3, "wrong_beam_count": len(WRONG_BEAMS),
    "duplicate_message": len(DUPLICATED_SCANS), "damaged_plan": 4,
    "plan_stamp_backwards": 1, "mode_stamp_jump": 1, "undecodable_message": 1,
}


def shard_of(dataset: Path) -> zarr.Group:
    (shard,) = complete_shards(dataset)
    return zarr.open_group(str(layout.shard_path(dataset, shard)), mode="r")


@pytest.fixture(scope="module")
def damaged(synthetic: Synthetic, tmp_path_factory: pytest.TempPathFactory
            ) -> tuple[Path, int, set[int]]:
    """The synthetic bag with every kind of damage, its clean sample count and the camera
    frames that were garbled (the ones three ticks pick)."""
    root = tmp_path_factory.mktemp("damaged")
    (clean,) = extract([synthetic.bag], root / "clean", workers=1)
    ticks = shard_of(root / "clean")[names.ARR_STAMP][:]
    items = c.read_bag(synthetic.bag)
    frames = [(c.stamp_ns(it.msg), it.index) for it in items if it.topic == c.CAMERA]
    chosen = {max(i for s, i in frames if s <= int(ticks[k])) for k in (2, 6, 10)}
    store = typestore(1)
    last_plan = [0]

    def edit(it: c.Item) -> tuple[c.Item, ...]:
        msg = it.msg
        if it.topic == c.CAMERA and it.index in chosen:
            msg = dataclasses.replace(msg, data=np.frombuffer(b"\xff\xd8 not a jpeg " * 9,
                                                               np.uint8))
        elif it.topic == c.LIDAR and it.index in WRONG_BEAMS:
            msg = dataclasses.replace(msg, ranges=msg.ranges[:1000].copy())
        elif it.topic == c.LIDAR and it.index in DUPLICATED_SCANS:
            return it, it._replace(log_ns=it.log_ns + c.MS)
        elif it.topic == c.PLAN:
            poses = list(msg.poses)
            if it.index in SHORT_PLANS:
                poses = poses[: SHORT_PLANS[it.index]]
            elif it.index in NAN_PLANS:
                k = NAN_PLANS[it.index]
                pose = poses[k]
                poses[k] = dataclasses.replace(pose, position=dataclasses.replace(
                    pose.position, x=float("nan")))
            elif it.index == FEW_POSES:
                poses = poses[:5]
            msg = dataclasses.replace(msg, poses=poses)
            if it.index == PLAN_BACKWARDS:
                msg = c.with_stamp(store, msg, last_plan[0] - 50 * c.MS)
            last_plan[0] = c.stamp_ns(it.msg)
        elif it.topic == c.MODE and it.index == MODE_JUMP:
            msg = c.with_stamp(store, msg, c.stamp_ns(msg) + 5 * c.S)
        return (it._replace(msg=msg),)

    bag = c.rewrite_bag(synthetic.bag, root / "damaged.bag", edit,
                        raw={(c.LIDAR, GARBLED_SCAN): b"\x07\x00\x00\x00garbage"})
    return bag, clean.n_samples, chosen


def test_each_damage_is_counted_and_warned(damaged: tuple[Path, int, set[int]], tmp_path: Path,
                                           cli: Cli, caplog: pytest.LogCaptureFixture) -> None:
    bag, n_clean, chosen = damaged
    assert len(chosen) == 3
    r = cli("extract", bag, "-o", tmp_path / "ds", "--workers", "1")
    assert r.code == 0, r
    group = shard_of(tmp_path / "ds")
    assert group.attrs[names.ATTR_SKIPS] == EXPECTED
    # Every damaged message had a stand-in: no sample is lost.
    assert group.attrs[names.ATTR_N_SAMPLES] == n_clean
    assert "skipped: " + ", ".join(f"{k} {v}" for k, v in sorted(EXPECTED.items())) in r.out
    warnings = [rec.getMessage() for rec in caplog.records if rec.levelname == "WARNING"]
    assert sum("does not decode; skipped" in w for w in warnings) == 3
    (backwards,) = [w for w in warnings if "header stamps go backwards" in w]
    assert c.PLAN in backwards and "using receive times" in backwards
    (jump,) = [w for w in warnings if "header stamps jump more than 1 s" in w]
    assert c.MODE in jump and "using receive times" in jump
    # The camera and LiDAR kept their header stamps: only the two damaged topics fell back.
    assert not any(c.CAMERA in w and "header stamps" in w for w in warnings)
    (summary,) = [w for w in warnings if "skipped damaged messages" in w]
    for reason, count in EXPECTED.items():
        assert f"{reason} {count}" in summary, summary
    assert any(c.LIDAR in w and "damaged message skipped" in w for w in warnings)


def test_wrong_beam_counts_are_resampled_when_configured(
    damaged: tuple[Path, int, set[int]], tmp_path: Path, cli: Cli
) -> None:
    bag, n_clean, _ = damaged
    config = tmp_path / "resample.toml"
    config.write_text('[topics.lidar]\non_wrong_beams = "resample"\n')
    r = cli("extract", bag, "-o", tmp_path / "ds", "--workers", "1", "--config", config)
    assert r.code == 0, r
    group = shard_of(tmp_path / "ds")
    expected = {k: v for k, v in EXPECTED.items() if k != "wrong_beam_count"}
    expected["resampled_beams"] = len(WRONG_BEAMS)
    assert group.attrs[names.ATTR_SKIPS] == expected
    assert group.attrs[names.ATTR_N_SAMPLES] == n_clean
    assert group[names.ARR_LIDAR].shape == (n_clean, 1081)
    assert np.isfinite(group[names.ARR_LIDAR][:]).all()
