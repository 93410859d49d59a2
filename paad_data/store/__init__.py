"""The dataset on disk: every file under ``DATASET/`` is read and written here.

``layout`` names the files and opens them; ``writer`` and ``chunks`` write and read whole
Zarr v3 chunk files; ``index`` builds ``index.parquet`` from the shards; ``install``
replaces files and shards atomically (write to a temporary name, then rename) and
recovers an interrupted install; ``splits`` reads a split file and checks its columns;
``hashing`` and ``validate`` check a dataset's integrity.
"""
