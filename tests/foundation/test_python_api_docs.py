"""Every Python example of docs/python-api.md, then of README.md, runs as written: in one
namespace, in order, in a folder holding ``recordings/`` (three days of synthetic runs), as
docs/python-api.md says. An example that no longer matches the API fails here."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOCS = (ROOT / "docs" / "python-api.md", ROOT / "README.md")
_BLOCK = re.compile(r"^```python\n(.*?)^```", re.DOTALL | re.MULTILINE)


def python_blocks(path: Path) -> list[str]:
    return _BLOCK.findall(path.read_text(encoding="utf-8"))


def test_the_docs_have_examples() -> None:
    counts = {path.name: len(python_blocks(path)) for path in DOCS}
    assert counts["python-api.md"] >= 8 and counts["README.md"] >= 1, counts


def test_every_example_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                            capsys: pytest.CaptureFixture[str]) -> None:
    from paad_data.synth import synthesize

    synthesize(tmp_path / "recordings", days=3, recordings_per_day=1, minutes=1.0, fmt="bag",
               seed=0, workers=1)
    monkeypatch.chdir(tmp_path)
    namespace: dict[str, object] = {"__name__": "__docs__"}
    for path in DOCS:
        for k, block in enumerate(python_blocks(path)):
            code = compile(block, f"{path.name}[example {k + 1}]", "exec")
            exec(code, namespace)
    printed = capsys.readouterr().out
    assert "Dataset(" in printed and "Split('default'" in printed
