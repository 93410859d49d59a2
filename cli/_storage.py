"""The command's resolver of URLs (``s3://``, ``gs://``, ...) to local paths: datasets,
split files, run folders and recordings are pulled or staged, and outputs uploaded, by
``paad_data.storage.session.Locations``; its scratch copies go when the command ends."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from paad_data.storage.session import Locations


def session() -> Locations:
    """A ``Locations`` closed (outputs uploaded, scratch removed) when the command ends."""
    import click

    from paad_data.storage.session import Locations

    return click.get_current_context().with_resource(Locations())
