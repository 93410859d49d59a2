"""--force and changed recordings: a kill while a shard is being replaced loses nothing.

The kill is simulated in-process at the rename that installs the new shard; the index is
left as the earlier run wrote it, as a real kill would leave it.
"""

from __future__ import annotations

import pathlib
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from bags import BagSpec, write_bag

from paad_data import names
from paad_data.config import ExtractConfig
from paad_data.extraction.run import extract, extract_recording
from paad_data.store import layout
from paad_data.store.index import complete_shards, write_index
from paad_data.store.install import recover_installs
from paad_data.store.validate import validate_dataset


class Killed(BaseException):
    """Stands for SIGKILL: nothing after it runs."""


def _kill_at_install(monkeypatch: pytest.MonkeyPatch, after: bool) -> None:
    """Die when the temporary shard is renamed into place, before or after the rename."""
    real = pathlib.Path.replace

    def replace(self: Path, target: str | Path) -> Path:
        installing = (self.parent.name == names.SHARDS_DIR
                      and self.name.startswith(names.TMP_PREFIX)
                      and not self.name.startswith(names.ASIDE_PREFIX)
                      and not Path(target).name.startswith(names.TMP_PREFIX))
        if installing and not after:
            raise Killed
        out = real(self, target)
        if installing:
            raise Killed
        return out

    monkeypatch.setattr(pathlib.Path, "replace", replace)


def _leftovers(ds: Path) -> list[str]:
    """Moved-aside shards (the killed run's own temporary shard is not counted: it is
    removed when that recording is next extracted)."""
    return [p.name for p in layout.shards_dir(ds).iterdir()
            if p.name.startswith((names.ASIDE_PREFIX, names.TRASH_PREFIX))]


def _index_shards(ds: Path) -> list[str]:
    return sorted(set(pq.read_table(layout.index_path(ds))[names.COL_SHARD].to_pylist()))


def test_kill_before_the_new_shard_is_in_restores_the_old(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    bag = write_bag(tmp_path / "a.bag", BagSpec(duration_s=6))
    ds = tmp_path / "ds"
    (first,) = extract([bag], ds)
    rows = pq.read_table(layout.index_path(ds))
    with monkeypatch.context() as m:
        _kill_at_install(m, after=False)
        with pytest.raises(Killed):
            extract_recording(bag, ds, ExtractConfig(), replaces=first.shard)
    # The window: the index names a shard that is only there under its moved-aside name.
    assert not layout.shard_path(ds, first.shard).exists()
    assert _index_shards(ds) == [first.shard]
    (again,) = extract([bag], ds)
    assert again.up_to_date and again.shard == first.shard
    assert complete_shards(ds) == [first.shard]
    assert pq.read_table(layout.index_path(ds)).equals(rows)
    assert _leftovers(ds) == []
    assert validate_dataset(ds).ok


def test_kill_after_a_changed_recording_is_in_keeps_only_the_new(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    bag = write_bag(tmp_path / "a.bag", BagSpec(duration_s=6))
    ds = tmp_path / "ds"
    (old,) = extract([bag], ds)
    bag.unlink()
    write_bag(bag, BagSpec(duration_s=7))  # new content: a new shard name
    with monkeypatch.context() as m:
        _kill_at_install(m, after=True)
        with pytest.raises(Killed):
            extract_recording(bag, ds, ExtractConfig(), replaces=old.shard)
    assert any(p.startswith(names.ASIDE_PREFIX) for p in _leftovers(ds))
    (new,) = extract([bag], ds)
    assert new.up_to_date and new.shard != old.shard
    assert complete_shards(ds) == [new.shard] == _index_shards(ds)
    assert _leftovers(ds) == []
    assert validate_dataset(ds).ok


def test_kill_before_a_changed_recording_is_in_restores_the_old(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    bag = write_bag(tmp_path / "a.bag", BagSpec(duration_s=6))
    ds = tmp_path / "ds"
    (old,) = extract([bag], ds)
    bag.unlink()
    write_bag(bag, BagSpec(duration_s=7))
    with monkeypatch.context() as m:
        _kill_at_install(m, after=False)
        with pytest.raises(Killed):
            extract_recording(bag, ds, ExtractConfig(), replaces=old.shard)
    assert complete_shards(ds) == []
    assert recover_installs(ds)
    write_index(ds)
    assert complete_shards(ds) == [old.shard] == _index_shards(ds)
    assert validate_dataset(ds).ok
    assert not recover_installs(ds)


def test_half_deleted_old_shard_is_removed(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "a.bag", BagSpec(duration_s=6))
    ds = tmp_path / "ds"
    (first,) = extract([bag], ds)
    trash = layout.shards_dir(ds) / f"{names.TRASH_PREFIX}{names.ASIDE_PREFIX}x.zarr"
    trash.mkdir()
    (trash / "zarr.json").write_text("{}")
    (again,) = extract([bag], ds)
    assert again.up_to_date and again.shard == first.shard
    assert _leftovers(ds) == []
