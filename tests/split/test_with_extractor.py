"""End to end with the real extractor: ROS1 bags -> `extract` -> `split` -> `validate`.

Bags come from the extraction tests' writer (tests/extract/bags.py); they start on
2022-04-15 UTC, one is shifted a day later, and one is moved by the config's [days].
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "extract"))

import bags

from paad_data import names
from paad_data.config import ExtractConfig
from paad_data.extraction.run import extract
from paad_data.splitting import SplitRequest, split_dataset
from paad_data.store.validate import array_checksums, validate_dataset

DAY_S = 86_400


@pytest.fixture(scope="module")
def extracted(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[Path], ExtractConfig]:
    root = tmp_path_factory.mktemp("e2e")
    spec = bags.BagSpec(duration_s=8.0, manual=[(5.0, 6.0)])
    paths = [bags.write_bag(root / "day1.bag", spec)]
    t0 = bags.T0
    try:
        bags.T0 = t0 + DAY_S * bags.S  # the writer reads its start time from the module
        paths.append(bags.write_bag(root / "day2.bag", spec))
    finally:
        bags.T0 = t0
    paths.append(bags.write_bag(root / "moved.bag", spec))
    config = ExtractConfig(days={"moved.bag": "2022-04-20"})
    extract(paths, root / "ds", config, workers=1)
    return root / "ds", paths, config


def test_extracted_dataset_splits_by_day_and_validates(extracted) -> None:
    dataset, _, _ = extracted
    assert validate_dataset(dataset).problems == []
    result = split_dataset(dataset, SplitRequest())  # 3 days: the last one is held out
    summary = json.loads((result.folder / names.SPLIT_SUMMARY_FILE).read_text())
    assert summary["splits"]["test"]["days"] == ["2022-04-20"]
    assert summary["splits"]["train"]["days"] == ["2022-04-15", "2022-04-16"]
    assert list(summary["day_overrides"].values()) == ["2022-04-20"]
    index = pq.read_table(dataset / names.INDEX_FILE)
    test = pq.read_table(result.folder / "test.parquet")
    moved = [r == "moved.bag" for r in index[names.COL_RECORDING].to_pylist()]
    assert test.num_rows == sum(moved)
    assert summary["splits"]["train"]["before"]["datapoints"] == index.num_rows - sum(moved)
    assert summary["splits"]["train"]["before"]["anomalous"] > 0
    report = validate_dataset(dataset)
    assert report.problems == []
    assert report.split_folders == [names.DEFAULT_SPLIT_NAME]


def test_two_extractions_have_equal_checksums(extracted, tmp_path: Path) -> None:
    dataset, paths, config = extracted
    again = tmp_path / "again"
    extract(paths, again, config, workers=1)
    assert array_checksums(again) == array_checksums(dataset)


def test_a_changed_day_override_extracts_the_recording_again(tmp_path, caplog) -> None:
    import logging

    bag = bags.write_bag(tmp_path / "moved.bag", bags.BagSpec(duration_s=5.0))
    ds = tmp_path / "ds"

    def days() -> set[str]:
        return set(pq.read_table(ds / names.INDEX_FILE)[names.COL_DAY].to_pylist())

    extract([bag], ds, ExtractConfig(), workers=1)
    assert days() == {"2022-04-15"}
    extract([bag], ds, ExtractConfig(days={"moved.bag": "2022-04-20"}), workers=1)
    assert days() == {"2022-04-20"}  # the day is not in the config hash: still noticed
    with caplog.at_level(logging.INFO):
        (again,) = extract([bag], ds, ExtractConfig(days={"moved.bag": "2022-04-20"}),
                           workers=1)
    assert again.up_to_date  # unchanged now
    extract([bag], ds, ExtractConfig(), workers=1)
    assert days() == {"2022-04-15"}
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        extract([bag], ds, ExtractConfig(days={"moved.bag ": "2022-04-20"}), workers=1)
    assert any("[days] names recordings not given here (a typo?): moved.bag ;"
               in r.getMessage() for r in caplog.records)
    assert days() == {"2022-04-15"}


def test_a_day_override_that_is_no_calendar_date_is_a_config_error() -> None:
    from paad_data.errors import ConfigError

    with pytest.raises(ConfigError, match=r'days: not a calendar date .*"a.bag" = "2021-13-45"'):
        ExtractConfig.from_dict({"days": {"a.bag": "2021-13-45", "b.bag": "2021-06-01"}},
                                source="x.toml")


def test_day_overrides_match_a_url_recording_by_its_file_name(caplog) -> None:
    import logging

    from paad_data.extraction.plan import plan

    config = ExtractConfig(days={"rec.bag": "2022-04-20"})
    with caplog.at_level(logging.WARNING):
        plan(["https://host/data/rec.bag?X-Amz-Signature=abc"], {}, config, force=False)
    assert not [r for r in caplog.records if "[days]" in r.getMessage()]
