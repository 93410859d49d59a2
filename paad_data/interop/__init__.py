"""The published PAAD dataset format (one CSV of text lists plus a PNG per sample).

``paad_csv`` parses and formats its rows, ``importer`` turns a CSV and its images into
a shard of a dataset, ``exporter`` writes a dataset's split back as CSV and PNGs that
the authors' loader reads.
"""
