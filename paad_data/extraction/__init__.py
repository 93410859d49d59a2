"""Extraction: recordings in, complete shards out.

``pipeline`` makes the single streaming pass over one recording (read, align, hand each
kept tick to the sample stage); ``helper`` runs the per-sample work in a process beside
the reading loop; ``run`` extracts a list of recordings into a dataset (skip what is up
to date, hash, name and install each shard, rebuild the index); ``executors`` runs it on
this machine or on a Dask cluster; ``inspect`` summarises a recording without writing.
"""
