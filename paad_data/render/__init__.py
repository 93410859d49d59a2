"""Pure rendering: the planned path projected into the camera view, and mirroring."""

from paad_data.render.projection import (
    mirror_sample_arrays,
    project_path,
    render_path_image,
)

__all__ = ["mirror_sample_arrays", "project_path", "render_path_image"]
