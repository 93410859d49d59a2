"""Building one datapoint: recording messages in, model inputs out.

This stage owns every step between a recording's messages and a datapoint's arrays:
which topic plays which role (``topics``), what a message means as an array (``decode``:
camera frames, LiDAR ranges, plan points, drive mode, intrinsics), and the one
``SampleBuilder`` (``builder``) that keeps the latest message of each stream, applies the
selection rule (``sampling.select``: by header stamp or by receive time), staleness and the
drive mode, and turns the chosen messages into ``image``, ``path_image``, ``path_xy`` and
``lidar``. Extraction, replay and ``preview --at`` all build their datapoints here, so a
model is scored on exactly the inputs it was trained on.
"""
