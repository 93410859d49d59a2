"""The mirror of every sample of the synthetic set: the path image is drawn anew from the
plan with y negated (not flipped), the image flipped, the scan reversed; and every stored
path image is the drawing of its stored plan."""

from __future__ import annotations

import numpy as np
from split_synthetic import SynthDataset

from paad_data import names
from paad_data.render import mirror_sample_arrays, render_path_image
from paad_data.store.layout import open_shard


def test_mirrored_path_image_matches_flipped_image_on_every_sample(
    seven_days: SynthDataset,
) -> None:
    checked = visible = 0
    for shard in seven_days.shards:
        group = open_shard(seven_days.root, shard)
        path_xy = group[names.ARR_PATH_XY][...]
        path_image = group[names.ARR_PATH_IMAGE][...]
        lidar = group[names.ARR_LIDAR][...]
        image = group[names.ARR_IMAGE][...]
        for i in range(len(path_xy)):
            m_image, m_path, m_xy, m_lidar = mirror_sample_arrays(image[i], path_xy[i], lidar[i])
            visible += bool(path_image[i].any())
            assert np.array_equal(path_image[i], render_path_image(path_xy[i])), (shard, i)
            assert np.array_equal(m_path, render_path_image(m_xy)), (shard, i)
            assert np.array_equal(m_image, image[i][:, ::-1])
            assert np.array_equal(m_lidar, lidar[i][::-1])
            np.testing.assert_array_equal(m_xy[:, 1], -path_xy[i][:, 1])
            checked += 1
    assert checked == seven_days.index.num_rows
    assert visible >= 0.9 * checked  # the comparison is not between blank images
