"""The same recordings and config give byte-identical arrays (``validate --checksums``)
whatever the output folder or the number of worker processes."""

from __future__ import annotations

from pathlib import Path

import pyarrow.parquet as pq

from paad_data.store import layout
from tests.faults.conftest import Cli, Reference


def checksum_lines(cli: Cli, dataset: Path) -> list[str]:
    r = cli("validate", dataset, "--checksums")
    assert r.code == 0, r
    lines = [line for line in r.out.splitlines() if "  " in line and "/" in line]
    return sorted(lines)


def test_same_bytes_across_folders_and_worker_counts(reference: Reference, tmp_path: Path,
                                                     cli: Cli) -> None:
    ref = checksum_lines(cli, reference.dataset)
    assert len(ref) == 3 * 6  # three shards of six arrays
    for workers in (2, 1):
        ds = tmp_path / f"workers{workers}"
        r = cli("extract", *reference.recordings, "-o", ds, "--workers", workers)
        assert r.code == 0, r
        assert checksum_lines(cli, ds) == ref
        assert pq.read_table(layout.index_path(ds)).equals(
            pq.read_table(layout.index_path(reference.dataset)))
