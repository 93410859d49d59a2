"""The findings reach every surface: the index's health column, ``inspect --json``, the
extraction's summary line, ``validate --health`` (a distinct exit code), and the optional
drops; datasets made before health stay readable."""

from __future__ import annotations

import dataclasses
import json
import logging
import shutil
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from health_support import FAULTS, KNOBS, Extracted, health

from paad_data import names
from paad_data.config import ExtractConfig, HealthConfig
from paad_data.errors import HealthGateError
from paad_data.extraction.run import extract
from paad_data.store import layout
from paad_data.store.index import complete_shards, write_index
from paad_data.synth import write_recording


def test_index_flags_the_samples_inside_each_span(faulty: Extracted) -> None:
    table = pq.read_table(layout.index_path(faulty.dataset))
    stamps = np.asarray(table[names.COL_STAMP].to_pylist(), dtype=np.int64)
    flags = table[names.COL_HEALTH].to_pylist()
    frozen = next(f for f in health(faulty)["findings"] if f["kind"] == "camera_frozen")
    inside = (stamps >= frozen["start_ns"]) & (stamps < frozen["end_ns"])
    assert inside.sum() >= 10  # 5.5 s at 3 Hz
    assert all("camera_frozen" in flags[i] for i in np.flatnonzero(inside))
    assert all("camera_frozen" not in flags[i] for i in np.flatnonzero(~inside))
    assert {"", "camera_frozen", "lidar_blinded", "plan_stale"} <= set(flags)


def test_drop_option_drops_and_counts_the_flagged_samples(faulty: Extracted,
                                                          tmp_path: Path) -> None:
    config = ExtractConfig(health=HealthConfig(drop_frozen_camera=True))
    assert config.sha256() != ExtractConfig().sha256()  # it changes the data
    (result,) = extract([faulty.path], tmp_path / "ds", config, workers=1)
    flagged = [f for f in pq.read_table(layout.index_path(faulty.dataset))[
        names.COL_HEALTH].to_pylist() if "camera_frozen" in f]
    assert result.drops["health_camera_frozen"] == len(flagged)
    assert result.n_samples == faulty.attrs[names.ATTR_N_SAMPLES] - len(flagged)
    kept = pq.read_table(layout.index_path(tmp_path / "ds"))[names.COL_HEALTH].to_pylist()
    assert not any("camera_frozen" in f for f in kept)


def test_thresholds_do_not_change_the_config_hash() -> None:
    loose = ExtractConfig(health=HealthConfig(frozen_camera_s=3.0, gap_factor=5.0))
    off = ExtractConfig(health=HealthConfig(enabled=False))
    assert loose.sha256() == ExtractConfig().sha256() == off.sha256()


def test_inspect_json_has_the_findings(faulty: Extracted, cli) -> None:  # type: ignore[no-untyped-def]
    got = cli("inspect", "--json", faulty.path)
    assert got.code == 0, got.err
    (report,) = json.loads(got.out)
    assert report["health"]["findings"] == health(faulty)["findings"]
    text = cli("inspect", faulty.path)
    assert "health: 4 findings: camera frozen 5.5 s at" in text.out
    assert "finding: lidar blinded 3.2 s at" in text.out


def test_extract_summary_line_names_the_findings(tmp_path: Path, cli,  # type: ignore[no-untyped-def]
                                                 caplog: pytest.LogCaptureFixture) -> None:
    rec = write_recording(tmp_path / "r.bag", fmt="bag", seed=5, minutes=0.5, knobs=KNOBS,
                          faults=FAULTS[:1])
    got = cli("extract", rec, "-o", tmp_path / "ds", "--workers", "1")
    assert got.code == 0, got.err
    line = next(x for x in got.out.splitlines() if x.startswith(str(rec)))
    assert "1 finding: camera frozen 5.5 s at " in line and "(fail)" in line
    again = cli("extract", rec, "-o", tmp_path / "ds")  # unchanged: read from the shard
    assert "unchanged" in again.out and "1 finding: camera frozen 5.5 s" in again.out
    assert cli("validate", "--health", tmp_path / "ds").code == HealthGateError.exit_code
    # Other thresholds: the same samples (the same config hash), another report, so the
    # shard is measured again and every surface follows the new settings.
    lax = tmp_path / "lax.toml"
    lax.write_text("[health]\nfrozen_camera_fail_s = 20\n")
    (shard,) = complete_shards(tmp_path / "ds")
    before = layout.shard_attrs(tmp_path / "ds", shard)
    caplog.set_level(logging.INFO, logger="paad_data.extraction.plan")
    caplog.clear()
    relaxed = cli("extract", rec, "-o", tmp_path / "ds", "--config", lax)
    assert relaxed.code == 0, relaxed.err
    line = next(x for x in relaxed.out.splitlines() if x.startswith(str(rec)))
    assert "extracted" in line and "camera frozen 5.5 s at " in line and "(fail)" not in line
    said = " ".join(caplog.messages)
    assert "health settings changed" in said and "frozen_camera_fail_s 5.0 -> 20" in said
    (shard,) = complete_shards(tmp_path / "ds")
    after = layout.shard_attrs(tmp_path / "ds", shard)
    assert after[names.ATTR_CONFIG_HASH] == before[names.ATTR_CONFIG_HASH]
    assert after[names.ATTR_N_SAMPLES] == before[names.ATTR_N_SAMPLES]
    assert [f["severity"] for f in after[names.ATTR_HEALTH]["findings"]] == ["warn"]
    assert cli("validate", "--health", tmp_path / "ds").code == 0
    caplog.clear()
    same = cli("extract", rec, "-o", tmp_path / "ds", "--config", lax)  # identical: left alone
    assert "unchanged" in same.out
    assert not any("health settings changed" in m for m in caplog.messages)
    # A span threshold: the findings (and so the index's flags) change too.
    strict = tmp_path / "strict.toml"
    strict.write_text("[health]\nfrozen_camera_s = 6.0\n")
    assert cli("extract", rec, "-o", tmp_path / "ds", "--config", strict).code == 0
    flags = pq.read_table(layout.index_path(tmp_path / "ds"))[names.COL_HEALTH].to_pylist()
    assert not any("camera_frozen" in f for f in flags)
    assert cli("validate", "--health", tmp_path / "ds").code == 0


def test_validate_health_is_a_ci_gate(faulty: Extracted, clean: Extracted, cli) -> None:  # type: ignore[no-untyped-def]
    bad = cli("validate", "--health", faulty.dataset)
    assert bad.code == HealthGateError.exit_code == 15
    assert "health fail:" in bad.err and "camera frozen 5.5 s" in bad.err
    assert "past their fail threshold" in bad.error_line()
    assert cli("validate", faulty.dataset).code == 0  # without --health: only the format
    good = cli("validate", "--health", "--json", clean.dataset)
    assert good.code == 0
    assert json.loads(good.out)["health"]["ok"] is True


def test_dataset_made_before_health_stays_readable(clean: Extracted, tmp_path: Path,
                                                   cli) -> None:  # type: ignore[no-untyped-def]
    old = tmp_path / "old"
    shutil.copytree(clean.dataset, old)
    (shard,) = (p for p in layout.shards_dir(old).iterdir() if p.suffix == ".zarr")
    meta_file = shard / "zarr.json"
    meta = json.loads(meta_file.read_text())
    del meta["attributes"][names.ATTR_HEALTH]
    meta_file.write_text(json.dumps(meta))
    # an index without the column, as earlier versions wrote it
    table = pq.read_table(layout.index_path(old)).drop_columns([names.COL_HEALTH])
    pq.write_table(table, layout.index_path(old))
    assert cli("validate", old).code == 0
    got = cli("validate", "--health", old)
    assert got.code == 0 and "no health measured" in got.err
    write_index(old)  # rebuilt: the column comes back, empty
    assert set(pq.read_table(layout.index_path(old))[names.COL_HEALTH].to_pylist()) == {""}
    assert dataclasses.asdict(ExtractConfig.from_dict(meta["attributes"]["config"])) == \
        dataclasses.asdict(ExtractConfig())


def test_health_table_is_printed_and_checked(tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    printed = cli("extract", "--print-config")
    assert "[health]\nenabled = true\n" in printed.out
    assert "drop_frozen_camera = false" in printed.out
    bad = tmp_path / "bad.toml"
    bad.write_text("[health]\nfrozen_camera_s = -1\n", encoding="utf-8")
    got = cli("inspect", "--config", bad, tmp_path)
    assert got.code == 3
    assert "health.frozen_camera_s: -1 is less than or equal to the minimum" in got.error_line()
