"""paad-data: robot recordings to PAAD failure-prediction training data.

The public API (docs/python-api.md)::

    import paad_data

    paad_data.extract(["day1.mcap", "day2.bag"], "dataset")
    paad_data.split("dataset", test_count=1)
    ds = paad_data.open_dataset("dataset")
    for batch in ds.split("default").train.loader(batch_size=16):
        ...

Importing this package stays light: each name below is imported on first use, and torch
only by what trains or predicts (``paad_data.model``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from paad_data.errors import PaadError

__version__ = "0.1.0"

if TYPE_CHECKING:
    from paad_data.api import (
        evaluate,
        extract,
        load_model,
        open_recording,
        predict,
        split,
        train,
        train_config,
    )
    from paad_data.config import ExtractConfig
    from paad_data.dataset import Dataset, Split, Subset, open_dataset

# public name: the module that defines it
_LAZY = {
    "open_dataset": "paad_data.dataset", "Dataset": "paad_data.dataset",
    "Split": "paad_data.dataset", "Subset": "paad_data.dataset",
    "extract": "paad_data.api", "split": "paad_data.api", "train": "paad_data.api",
    "train_config": "paad_data.api", "evaluate": "paad_data.api",
    "open_recording": "paad_data.api", "load_model": "paad_data.api",
    "predict": "paad_data.api", "ExtractConfig": "paad_data.config",
}

__all__ = ["Dataset", "ExtractConfig", "PaadError", "Split", "Subset", "__version__",
           "evaluate", "extract", "load_model", "open_dataset", "open_recording", "predict",
           "split", "train", "train_config"]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'paad_data' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
