"""Object storage: URLs (``s3://``, ``gs://``, ``memory://``, ``file://``, ``http(s)://``)
for recordings, datasets, split files and run folders, through fsspec (s3fs, gcsfs).

``location`` tells a URL from a local path; ``fs`` opens the filesystem of a URL with the
storage options of ``paad.toml`` and turns the back ends' errors into ``errors``'s;
``dataset`` is a dataset on a store, with the commit protocol of docs/dataset-format.md;
``session`` gives commands local paths for URLs (pulled in, pushed back when done).
"""
