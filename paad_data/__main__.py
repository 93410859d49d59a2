"""``python -m paad_data``: the same CLI as the ``paad-data`` command."""

from paad_data.cli._entry import run

if __name__ == "__main__":
    run()
