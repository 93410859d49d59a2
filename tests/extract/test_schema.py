"""An extracted dataset matches schemas/dataset.schema.json (dataset.json, shard, index)."""

from __future__ import annotations

import json

import jsonschema
import pyarrow.parquet as pq
import zarr
from bags import BagSpec, write_bag

from paad_data import names
from paad_data.extraction.run import extract
from paad_data.resources import load_json_schema
from paad_data.store import layout


def test_extracted_dataset_follows_the_schema(tmp_path) -> None:
    bag = write_bag(tmp_path / "s.bag", BagSpec(duration_s=6))
    (result,) = extract([bag], tmp_path / "ds")
    schema = load_json_schema("dataset.schema.json")
    meta = json.loads((tmp_path / "ds" / names.DATASET_META_FILE).read_text())
    jsonschema.Draft202012Validator(schema).validate(meta)
    group = zarr.open_group(str(layout.shard_path(tmp_path / "ds", result.shard)), mode="r")
    shard = {
        "attributes": group.attrs.asdict(),
        # dtype: the data type zarr.json names (variable_length_bytes for stored frames)
        "arrays": {n: {"shape": list(group[n].shape),
                       "dtype": str(group[n].metadata.to_dict()["data_type"]),
                       "chunks": list(group[n].chunks)} for n in names.SHARD_ARRAYS},
    }
    part = {"$ref": "#/$defs/shard", "$defs": schema["$defs"]}
    jsonschema.Draft202012Validator(part).validate(shard)
    table = pq.read_table(layout.index_path(tmp_path / "ds"))
    columns = {f.name: str(f.type) for f in table.schema}
    jsonschema.Draft202012Validator({"$ref": "#/$defs/index", "$defs": schema["$defs"]}).validate(
        columns
    )
    assert list(columns) == [*names.INDEX_COLUMNS, names.COL_HEALTH]
    # The test bag repeats its LiDAR scan: flagged, as the shard's findings say.
    kinds = {f["kind"] for f in shard["attributes"][names.ATTR_HEALTH]["findings"]}
    assert set(table[names.COL_HEALTH].to_pylist()) <= {"", *kinds}
    assert "lidar_frozen" in kinds
